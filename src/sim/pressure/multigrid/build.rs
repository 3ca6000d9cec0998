//! Building the level hierarchy: the finest level from the system, each coarser one from its
//! children's votes, with its stencil, its fluid cells in row spans and the interpolation stencils that bend at solids.
//!
//! It runs every projection (the fluid moves), so it is written to be cheap: the per-cell
//! passes are selects that vectorise, compiled twice and picked at run time like the smoother
//! (`avx2_twins!`), and the fluid lists are built by branch-free compaction. On a fine-grained
//! executor the finest level and the votes read from big levels run in bands of rows (each
//! band's fluid list kept apart and the lists joined in order), the same levels as one band.

use super::{AIR, COARSEST_CELLS, FLUID, Level, Multigrid, PIECES, SOLID, join_lists, transfers};
use crate::sim::CellType;
use crate::sim::cpu::avx2_twins;
use crate::sim::parallel::{Executor, Job, split_at_bounds, split_from};
use crate::sim::pressure::PressureSystem;

impl Level {
    /// The rows that obstacles cut, from the system's cut operator (none while no obstacle cuts
    /// faces): the finest level's [`Level::cut`].
    fn take_cut_rows(&mut self, system: &PressureSystem) {
        self.cut.clear();
        self.cut.extend_from_slice(&system.cut.rows);
    }

    fn resize(&mut self, nx: usize, ny: usize) {
        self.nx = nx;
        self.ny = ny;
        let n = nx * ny;
        self.kind.clear();
        self.kind.resize(n, SOLID);
        // `x`, the stencil and `b` are read across each row's span, so they are zero outside the
        // fluid; `r` is written across the spans before it is read.
        for v in [&mut self.x, &mut self.diag, &mut self.inv_diag] {
            v.clear();
            v.resize(n, 0.0);
        }
        for v in [&mut self.b, &mut self.r] {
            v.resize(n, 0.0);
        }
    }

    /// The finest level: the system itself (its air faces may carry ghost-fluid weights), not a
    /// re-discretisation. Its stencil is the system's at the fluid cells, written in one pass over
    /// the grid with the cell kinds; its fluid cells are `fluid_cells` with an equation
    /// (`diag > 0`), in row order, found without scanning the grid.
    ///
    /// From [`BUILD_PARALLEL_FLUID`] fluid cells on a fine-grained executor the rows are cut
    /// into [`PIECES`] bands holding equal shares of the fluid, each built alone into its own
    /// list, and the lists joined in order: the same level as one band gives.
    fn build_fine(
        &mut self,
        system: &PressureSystem,
        cell_type: &[CellType],
        fluid_cells: &[u32],
        ny: usize,
        lists: &mut Vec<Vec<u32>>,
        exec: &impl Executor,
    ) {
        let nx = system.nx;
        let n = nx * ny;
        self.nx = nx;
        self.ny = ny;
        assert!(cell_type.len() == n && system.diag.len() == n && system.inv_diag.len() == n);
        // Every cell of `kind`, `diag`, `inv_diag` and `x` is written below (`x` is zero outside
        // the fluid); `b` and `r` are written before they are read.
        for v in [
            &mut self.x,
            &mut self.b,
            &mut self.r,
            &mut self.diag,
            &mut self.inv_diag,
        ] {
            v.resize(n, 0.0);
        }
        self.kind.resize(n, SOLID);
        self.spans.clear();
        self.spans.resize(ny, [0, 0]);
        let m = fluid_cells.len();
        let bands = if m < split_from(exec, usize::MAX, BUILD_PARALLEL_FLUID) {
            1
        } else {
            PIECES
        };
        // Band `k` holds rows `rows[k]..rows[k + 1]`, from the row of its share's first cell.
        let mut rows = [ny; PIECES + 1];
        rows[0] = 0;
        for (k, r) in rows.iter_mut().enumerate().take(bands).skip(1) {
            *r = (fluid_cells[k * m / bands] as usize / nx).min(ny);
        }
        let rows = &rows[..=bands];
        let cuts: Vec<usize> = rows.iter().map(|&r| r * nx).collect();
        let fluid: Vec<&[u32]> = cuts
            .windows(2)
            .map(|w| {
                let (lo, hi) = (
                    fluid_cells.partition_point(|&c| (c as usize) < w[0]),
                    fluid_cells.partition_point(|&c| (c as usize) < w[1]),
                );
                &fluid_cells[lo..hi]
            })
            .collect();
        lists.resize_with(bands, Vec::new);
        let jobs: Vec<Job> = split_at_bounds(&mut self.kind, &cuts)
            .into_iter()
            .zip(split_at_bounds(&mut self.diag, &cuts))
            .zip(split_at_bounds(&mut self.inv_diag, &cuts))
            .zip(split_at_bounds(&mut self.x, &cuts))
            .zip(split_at_bounds(&mut self.spans, rows))
            .zip(lists.iter_mut())
            .zip(fluid)
            .enumerate()
            .map(
                |(k, ((((((kind, diag), inv_diag), x), spans), cells), fluid))| {
                    let range = cuts[k]..cuts[k + 1];
                    let band = FineBand {
                        first_row: rows[k],
                        kind,
                        diag,
                        inv_diag,
                        x,
                        cell_type: &cell_type[range.clone()],
                        system_diag: &system.diag[range.clone()],
                        system_inv: &system.inv_diag[range],
                        fluid,
                        spans,
                        cells,
                    };
                    Box::new(move || {
                        band.cells.clear();
                        band.build(nx, ny);
                    }) as Job
                },
            )
            .collect();
        if bands == 1 {
            // One band: its list is the level's, taken over without a copy.
            jobs.into_iter().for_each(|job| job());
            std::mem::swap(&mut self.cells, &mut lists[0]);
        } else {
            exec.run(jobs);
            join_lists(lists, &mut self.cells);
        }
        self.span_cells = self.spans.iter().map(|&[lo, hi]| (hi - lo) as usize).sum();
    }

    /// Builds the stencil (counted from the open neighbours), the fluid cell list and the row
    /// spans from `kind`.
    ///
    /// Two passes a row: the stencil, with selects only so that it vectorises; then the fluid
    /// cells, each written to the list and the list advanced by one only if it has an
    /// equation, so that a fluid cell next to air or solid costs no mispredicted branch.
    fn build_stencil(&mut self) {
        let (nx, ny) = (self.nx, self.ny);
        self.cells.clear();
        self.cells.resize(nx * ny, 0);
        let mut len = 0;
        self.spans.clear();
        self.spans.resize(ny, [0, 0]);
        self.span_cells = 0;
        for j in 1..ny - 1 {
            let row = j * nx;
            let (up, mid, down) = (
                &self.kind[row - nx..row],
                &self.kind[row..row + nx],
                &self.kind[row + nx..row + 2 * nx],
            );
            coarse_stencil(
                up,
                mid,
                down,
                &mut self.diag[row..row + nx],
                &mut self.inv_diag[row..row + nx],
            );
            let (mut lo, mut hi) = (nx, 0);
            for i in 1..nx - 1 {
                let c = row + i;
                let equation = self.diag[c] > 0.0;
                if !equation && self.kind[c] == FLUID {
                    // Walled in on all sides: no equation.
                    self.kind[c] = SOLID;
                }
                self.cells[len] = c as u32;
                len += equation as usize;
                lo = if equation { lo.min(i) } else { lo };
                hi = if equation { i + 1 } else { hi };
            }
            if hi > 0 {
                self.spans[j] = [lo as u32, hi as u32];
                self.span_cells += hi - lo;
            }
        }
        self.cells.truncate(len);
        // A dilation of the solid cells by one, along the rows and then across them (the ring
        // is solid, so the first and last cells and rows need no neighbours).
        let n = nx * self.ny;
        let (kind, along) = (&self.kind, &mut self.along_solid);
        along.clear();
        along.resize(n, true);
        for c in 1..n - 1 {
            along[c] = (kind[c - 1] | kind[c] | kind[c + 1]) & SOLID != 0;
        }
        self.near_solid.clear();
        self.near_solid.resize(n, true);
        for c in nx..n - nx {
            self.near_solid[c] = along[c - nx] | along[c] | along[c + nx];
        }
    }
}

/// Children vote: any air makes the parent air, else any fluid makes it fluid.
///
/// Coarse cell `I ≥ 1` covers fine cells `2I − 2` and `2I − 1` (see `parent`); the ring and
/// cells without children stay solid. Writes the coarse rows from `first_row` that `out` holds
/// (`cnx` cells a row, `cny` rows in the level).
fn vote(fine: &Level, out: &mut [u8], cnx: usize, cny: usize, first_row: usize) {
    // A repeated child (past the fine grid's last row or column) changes no OR.
    const VOTE: [u8; 8] = {
        let mut t = [SOLID; 8];
        let mut v = 0;
        while v < 8 {
            t[v] = if v as u8 & AIR != 0 {
                AIR
            } else if v as u8 & FLUID != 0 {
                FLUID
            } else {
                SOLID
            };
            v += 1;
        }
        t
    };
    let (fnx, fny) = (fine.nx, fine.ny);
    for (r, out) in out.chunks_exact_mut(cnx).enumerate() {
        let cj = first_row + r;
        if cj == 0 || cj + 1 >= cny {
            continue;
        }
        let (j0, j1) = (2 * cj - 2, (2 * cj - 1).min(fny - 1));
        if j0 >= fny {
            break;
        }
        let (r0, r1) = (&fine.kind[j0 * fnx..][..fnx], &fine.kind[j1 * fnx..][..fnx]);
        for (ci, k) in out.iter_mut().enumerate().take(cnx - 1).skip(1) {
            let (i0, i1) = (2 * ci - 2, (2 * ci - 1).min(fnx - 1));
            *k = VOTE[((r0[i0] | r0[i1] | r1[i0] | r1[i1]) & 7) as usize];
        }
    }
}

/// Fluid cells from which [`Level::build_fine`] cuts its rows into bands on an executor whose
/// batches start within a microsecond; a task pool never gets it.
const BUILD_PARALLEL_FLUID: usize = 8_192;

/// Rows `first_row..` of the finest level, built alone: its cells' kinds, stencil and `x`, the
/// rows' spans and the band's fluid cells with an equation.
struct FineBand<'a> {
    first_row: usize,
    kind: &'a mut [u8],
    diag: &'a mut [f32],
    inv_diag: &'a mut [f32],
    x: &'a mut [f32],
    /// The grid's cell types and the system's stencil over the same cells as `kind`.
    cell_type: &'a [CellType],
    system_diag: &'a [f32],
    system_inv: &'a [f32],
    /// The grid's fluid cells in these rows, in index order (grid indices).
    fluid: &'a [u32],
    /// The rows' spans, zero on entry.
    spans: &'a mut [[u32; 2]],
    /// Receives the fluid cells with an equation, in order.
    cells: &'a mut Vec<u32>,
}

impl FineBand<'_> {
    fn build(self, nx: usize, ny: usize) {
        let base = self.first_row * nx;
        self.x.fill(0.0);
        // The stencil is kept at the fluid cells only, whatever the system holds elsewhere.
        fine_stencil(
            self.kind,
            self.diag,
            self.inv_diag,
            self.cell_type,
            self.system_diag,
            self.system_inv,
        );
        // The current row and its span so far, kept in registers and stored when the row ends.
        let mut row = self.first_row;
        let (mut row_start, mut row_end) = (row * nx, row * nx + nx);
        let (mut lo, mut hi) = (0u32, 0u32);
        for &c in self.fluid {
            let c = c as usize;
            if c - base >= self.kind.len() || self.kind[c - base] != FLUID {
                continue;
            }
            if c >= row_end {
                self.spans[row - self.first_row] = [lo, hi];
                row = c / nx;
                row_start = row * nx;
                row_end = row_start + nx;
                (lo, hi) = (0, 0);
            }
            // In index order, as the grid collects them (a cell behind the current row would
            // otherwise be lost).
            assert!(c >= row_start, "fluid cells out of index order at {c}");
            let (i, j) = (c - row_start, row);
            // The level's ring stays solid (stencils need no bounds checks).
            if i == 0 || j == 0 || i + 1 >= nx || j + 1 >= ny {
                self.kind[c - base] = SOLID;
                self.diag[c - base] = 0.0;
                self.inv_diag[c - base] = 0.0;
                continue;
            }
            self.cells.push(c as u32);
            if lo == hi {
                lo = i as u32;
            }
            hi = i as u32 + 1;
        }
        if let Some(span) = self.spans.get_mut(row - self.first_row) {
            *span = [lo, hi];
        }
    }
}

/// A coarse level's stencil along the inner cells of one row (`mid`, between rows `up` and
/// `down`): the count of open neighbours at a fluid cell that has any, zero elsewhere.
///
/// `1 / count` is a division, which vectorises; its quotients are the correctly rounded ones a
/// table of `1/1 … 1/4` would hold.
#[inline(always)]
fn coarse_stencil_body(up: &[u8], mid: &[u8], down: &[u8], diag: &mut [f32], inv_diag: &mut [f32]) {
    let n = mid.len();
    let (up, down, diag, inv_diag) = (&up[..n], &down[..n], &mut diag[..n], &mut inv_diag[..n]);
    for i in 1..n - 1 {
        let open = |k: u8| (k != SOLID) as u32;
        let count = open(mid[i - 1]) + open(mid[i + 1]) + open(up[i]) + open(down[i]);
        let equation = mid[i] == FLUID && count > 0;
        let count = count as f32;
        diag[i] = if equation { count } else { 0.0 };
        inv_diag[i] = if equation { 1.0 / count } else { 0.0 };
    }
}

/// The finest level's kind and stencil at every cell: the system's at fluid cells with an
/// equation; a fluid cell without one (walled in) counts as solid.
///
/// Written with selects only, over plain slices, so that the loop vectorises.
#[inline(always)]
fn fine_stencil_body(
    kind: &mut [u8],
    diag: &mut [f32],
    inv_diag: &mut [f32],
    cell_type: &[CellType],
    system_diag: &[f32],
    system_inv: &[f32],
) {
    let n = kind.len();
    let (diag, inv_diag) = (&mut diag[..n], &mut inv_diag[..n]);
    let (cell_type, system_diag, system_inv) =
        (&cell_type[..n], &system_diag[..n], &system_inv[..n]);
    for c in 0..n {
        let (t, d, i) = (cell_type[c], system_diag[c], system_inv[c]);
        let fluid = t == CellType::Fluid && d > 0.0;
        kind[c] = if fluid {
            FLUID
        } else if t == CellType::Air {
            AIR
        } else {
            SOLID
        };
        diag[c] = if fluid { d } else { 0.0 };
        inv_diag[c] = if fluid { i } else { 0.0 };
    }
}

avx2_twins! {
    /// [`coarse_stencil_body`], eight cells at a time where the CPU has AVX2.
    fn coarse_stencil / coarse_stencil_avx2 = coarse_stencil_body(
        up: &[u8],
        mid: &[u8],
        down: &[u8],
        diag: &mut [f32],
        inv_diag: &mut [f32]
    );

    /// [`fine_stencil_body`], eight cells at a time where the CPU has AVX2.
    fn fine_stencil / fine_stencil_avx2 = fine_stencil_body(
        kind: &mut [u8],
        diag: &mut [f32],
        inv_diag: &mut [f32],
        cell_type: &[CellType],
        system_diag: &[f32],
        system_inv: &[f32]
    );
}

impl Multigrid {
    /// Builds the levels for the system of the fine grid (`cell_type` with `system`'s stencil).
    ///
    /// `fluid_cells` are the grid's fluid cells in index order (those with an equation are
    /// the finest level's).
    #[cfg(test)]
    pub fn build(
        &mut self,
        system: &PressureSystem,
        cell_type: &[CellType],
        fluid_cells: &[u32],
        ny: usize,
    ) {
        self.build_on(
            system,
            cell_type,
            fluid_cells,
            ny,
            &crate::sim::parallel::Serial,
        );
    }

    /// `build`, its finest level on `exec`'s threads (the same levels).
    pub fn build_on(
        &mut self,
        system: &PressureSystem,
        cell_type: &[CellType],
        fluid_cells: &[u32],
        ny: usize,
        exec: &impl Executor,
    ) {
        assert_eq!(
            system.inv_diag.len(),
            system.diag.len(),
            "the system's 1/diag is built"
        );
        if self.levels.is_empty() {
            self.levels.push(Level::default());
        }
        self.levels[0].build_fine(system, cell_type, fluid_cells, ny, &mut self.lists, exec);
        self.levels[0].take_cut_rows(system);
        let parallel_from = split_from(exec, usize::MAX, BUILD_PARALLEL_FLUID);
        let mut used = 1;
        loop {
            let (fnx, fny, fluid) = {
                let f = &self.levels[used - 1];
                (f.nx, f.ny, f.cells.len())
            };
            let (cnx, cny) = (fnx.div_ceil(2) + 2, fny.div_ceil(2) + 2);
            if fluid < COARSEST_CELLS * 4 || cnx < 6 || cny < 6 {
                break;
            }
            if self.levels.len() == used {
                self.levels.push(Level::default());
            }
            let (done, rest) = self.levels.split_at_mut(used);
            let (fine, coarse) = (&done[used - 1], &mut rest[0]);
            let fine: &Level = fine;
            coarse.resize(cnx, cny);
            // The first coarsening reads the whole fine grid: on the executor from
            // `parallel_from` fine fluid cells, in bands of coarse rows.
            let (bands, threads) = if fine.cells.len() >= parallel_from {
                (PIECES, true)
            } else {
                (1, false)
            };
            let rows: Vec<usize> = (0..=bands).map(|k| k * cny / bands).collect();
            let cuts: Vec<usize> = rows.iter().map(|&r| r * cnx).collect();
            let jobs: Vec<Job> = split_at_bounds(&mut coarse.kind, &cuts)
                .into_iter()
                .enumerate()
                .map(|(k, out)| {
                    let first = rows[k];
                    Box::new(move || vote(fine, out, cnx, cny, first)) as Job
                })
                .collect();
            if threads {
                exec.run(jobs);
            } else {
                jobs.into_iter().for_each(|job| job());
            }
            coarse.build_stencil();
            transfers::bends(
                &mut done[used - 1],
                coarse,
                &mut self.bend_lists,
                parallel_from,
                exec,
            );
            used += 1;
        }
        self.used = used;
    }
}

#[cfg(test)]
mod tests;
