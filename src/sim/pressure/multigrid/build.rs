//! Building the level hierarchy: the finest level from the system, each coarser one from its
//! children's votes, with its stencil, its fluid cells in row spans and the interpolation stencils that bend at solids.
//!
//! It runs every projection (the fluid moves), so it is written to be cheap: the per-cell
//! passes are selects that vectorise, compiled twice and picked at run time like the smoother
//! (`avx2_twins!`), and the fluid lists are built by branch-free compaction.

use super::{AIR, COARSEST_CELLS, FLUID, Level, Multigrid, SOLID, transfers};
use crate::sim::CellType;
use crate::sim::cpu::avx2_twins;
use crate::sim::pressure::PressureSystem;

impl Level {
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
    fn build_fine(
        &mut self,
        system: &PressureSystem,
        cell_type: &[CellType],
        fluid_cells: &[u32],
        ny: usize,
    ) {
        let nx = system.nx;
        let n = nx * ny;
        self.nx = nx;
        self.ny = ny;
        assert!(cell_type.len() == n && system.diag.len() == n && system.inv_diag.len() == n);
        // Every cell of `kind`, `diag` and `inv_diag` is written below; `x` must be zero outside
        // the fluid, `b` and `r` are written before they are read.
        self.kind.resize(n, SOLID);
        self.x.clear();
        self.x.resize(n, 0.0);
        for v in [&mut self.b, &mut self.r] {
            v.resize(n, 0.0);
        }
        // The stencil is kept at the fluid cells only, whatever the system holds elsewhere.
        self.diag.resize(n, 0.0);
        self.inv_diag.resize(n, 0.0);
        fine_stencil(
            &mut self.kind,
            &mut self.diag,
            &mut self.inv_diag,
            cell_type,
            &system.diag,
            &system.inv_diag,
        );
        self.cells.clear();
        self.cells.reserve(fluid_cells.len());
        self.spans.clear();
        self.spans.resize(ny, [0, 0]);
        // The current row and its span so far, kept in registers and stored when the row ends.
        let (mut row, mut row_start, mut row_end) = (0, 0, nx);
        let (mut lo, mut hi) = (0u32, 0u32);
        for &c in fluid_cells {
            let c = c as usize;
            if c >= n || self.kind[c] != FLUID {
                continue;
            }
            if c >= row_end {
                self.spans[row] = [lo, hi];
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
                self.kind[c] = SOLID;
                self.diag[c] = 0.0;
                self.inv_diag[c] = 0.0;
                continue;
            }
            self.cells.push(c as u32);
            if lo == hi {
                lo = i as u32;
            }
            hi = i as u32 + 1;
        }
        self.spans[row] = [lo, hi];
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
    pub fn build(
        &mut self,
        system: &PressureSystem,
        cell_type: &[CellType],
        fluid_cells: &[u32],
        ny: usize,
    ) {
        assert_eq!(
            system.inv_diag.len(),
            system.diag.len(),
            "the system's 1/diag is built"
        );
        if self.levels.is_empty() {
            self.levels.push(Level::default());
        }
        self.levels[0].build_fine(system, cell_type, fluid_cells, ny);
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
            // Children vote: any air makes the parent air, else any fluid makes it fluid. Coarse
            // cell `I ≥ 1` covers fine cells `2I − 2` and `2I − 1` (see `parent`); the ring and
            // cells without children stay solid.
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
            for cj in 1..cny - 1 {
                let (j0, j1) = (2 * cj - 2, (2 * cj - 1).min(fny - 1));
                if j0 >= fny {
                    break;
                }
                let (r0, r1) = (&fine.kind[j0 * fnx..][..fnx], &fine.kind[j1 * fnx..][..fnx]);
                let out = &mut coarse.kind[cj * cnx..][..cnx];
                for (ci, k) in out.iter_mut().enumerate().take(cnx - 1).skip(1) {
                    let (i0, i1) = (2 * ci - 2, (2 * ci - 1).min(fnx - 1));
                    *k = VOTE[((r0[i0] | r0[i1] | r1[i0] | r1[i1]) & 7) as usize];
                }
            }
            coarse.build_stencil();
            transfers::bends(&mut done[used - 1], coarse);
            used += 1;
        }
        self.used = used;
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests_support::{fluid_of, pool};
    use super::*;

    #[test]
    fn every_level_counts_its_open_neighbours_and_lists_its_fluid_in_row_spans() {
        let (nx, ny) = (97, 71);
        let (mut system, mut types) = pool(nx, ny, 50);
        // A solid block, a walled-in fluid cell beside it and scattered air inside the water.
        for j in 10..22 {
            for i in 30..45 {
                types[i + j * nx] = CellType::Solid;
            }
        }
        types[45 + 30 * nx] = CellType::Solid;
        types[47 + 30 * nx] = CellType::Solid;
        types[46 + 29 * nx] = CellType::Solid;
        types[46 + 31 * nx] = CellType::Solid;
        for k in 0..25 {
            types[(7 + k * 13) % (nx - 2) + 1 + (5 + k % 40) * nx] = CellType::Air;
        }
        super::super::tests_support::restencil(&mut system, &types);
        assert_eq!(
            system.diag[46 + 30 * nx],
            0.0,
            "the walled-in cell has no equation"
        );
        let mut mg = Multigrid::default();
        mg.build(&system, &types, &fluid_of(&system), ny);
        assert!(mg.depth() >= 3, "{} levels", mg.depth());
        let fine = &mg.levels[0];
        assert_eq!(
            fine.kind[46 + 30 * nx],
            SOLID,
            "a walled-in cell counts as solid"
        );
        for (l, level) in mg.levels[..mg.depth()].iter().enumerate() {
            let nx = level.nx;
            let mut cells = Vec::new();
            for c in 0..level.kind.len() {
                let (i, j) = (c % nx, c / nx);
                let inner = i > 0 && j > 0 && i + 1 < nx && j + 1 < level.ny;
                if level.kind[c] != FLUID {
                    assert_eq!(
                        (level.diag[c], level.inv_diag[c]),
                        (0.0, 0.0),
                        "level {l} cell {c}"
                    );
                    continue;
                }
                assert!(inner, "level {l}: fluid on the ring at {c}");
                cells.push(c as u32);
                let open = |k: usize| (level.kind[k] != SOLID) as u32 as f32;
                let count = open(c - 1) + open(c + 1) + open(c - nx) + open(c + nx);
                if l == 0 {
                    // The finest level is the system itself.
                    assert_eq!(level.diag[c], system.diag[c], "level 0 cell {c}");
                } else {
                    assert_eq!(level.diag[c], count, "level {l} cell {c}");
                }
                assert!(count > 0.0, "level {l}: fluid cell {c} is walled in");
                assert_eq!(level.inv_diag[c], 1.0 / level.diag[c], "level {l} cell {c}");
            }
            assert_eq!(level.cells, cells, "level {l}: fluid list");
            // Each row's span runs from its first fluid cell to just past its last.
            let mut span_cells = 0;
            for (j, &[lo, hi]) in level.spans.iter().enumerate() {
                let row: Vec<usize> = cells
                    .iter()
                    .map(|&c| c as usize)
                    .filter(|c| c / nx == j)
                    .map(|c| c % nx)
                    .collect();
                let want = match (row.first(), row.last()) {
                    (Some(&a), Some(&b)) => [a as u32, b as u32 + 1],
                    _ => [lo, lo],
                };
                assert_eq!([lo, hi], want, "level {l} row {j}");
                span_cells += (hi - lo) as usize;
            }
            assert_eq!(level.span_cells, span_cells, "level {l}");
        }
    }
}
