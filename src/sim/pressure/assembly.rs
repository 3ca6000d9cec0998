//! Assembling the pressure system: one row of the Poisson equation per fluid cell.
//!
//! For fluid cell `c` the diagonal is the sum of its four neighbours' weights (0 through a solid
//! face, 1 to a fluid cell, 1 to air with the surface at the air cell's centre, `1/θ` with the
//! sub-cell surface: the ghost-fluid weight of Gibou et al. 2002, `θ` from the densities of the
//! air cell, `c` and the cell beyond `c`), and the right-hand side is the
//! drift target minus the velocity divergence (Bridson, *Fluid Simulation for Computer
//! Graphics*, ch. 5).
//!
//! The fluid cells come in index order, so they fall into runs of consecutive cells (a row's
//! water between two walls is one run). Each run is assembled densely, every cell with the same
//! branch-free arithmetic, which lets the loop run eight cells wide; it is compiled twice, as
//! written and for AVX2, and chosen at run time (`avx2_twins!` in `sim::cpu`). Per cell these
//! are the operations of the cell-by-cell form, in the same order and without fused
//! multiply-adds, so the result is the same to the bit (a test compares both). In a perf
//! profile at res 200 the cell-by-cell loop took about 7 ns a fluid cell, most of it branches on
//! the neighbours' types; the runs take about 2.
//!
//! Each cell's row is its own, so the grid can be cut into stretches that hold equal shares of
//! the fluid cells and each assembled (and cleared before) on its own thread: the projection
//! does so on the step's team from 8,192 fluid cells, the same bits as one stretch.

use super::{CutRow, PressureSystem};
use super::{drift_for, surface_fraction_of, surface_reference};
use crate::sim::cpu::avx2_twins;
use crate::sim::{CellType, CutFaces};

/// What the assembly reads for every cell: the grid's fields and the projection's constants.
#[derive(Clone, Copy, Debug)]
pub(super) struct Fields<'a> {
    pub types: &'a [CellType],
    pub density: &'a [f32],
    pub u: &'a [f32],
    pub v: &'a [f32],
    pub nx: usize,
    pub rest_density: f32,
    /// Drift compensation's stiffness times `h/dt` (0 when it is off).
    pub drift: f32,
}

/// The runs of consecutive indices in `cells`, in their order, as index ranges.
fn runs(cells: &[u32]) -> impl Iterator<Item = std::ops::Range<usize>> + '_ {
    let mut k = 0;
    std::iter::from_fn(move || {
        let lo = *cells.get(k)? as usize;
        let mut len = 1;
        while k + len < cells.len() && cells[k + len] as usize == lo + len {
            len += 1;
        }
        k += len;
        Some(lo..lo + len)
    })
}

/// Writes the diagonal, its inverse and the right-hand side of every cell in `fluid_cells`
/// (none on the grid's border; index order gives the longest runs, any order is correct) into
/// `system`, whose vectors must be zero there. A cell walled in on every side keeps zeros (no
/// equation).
#[cfg(test)]
pub(super) fn assemble(
    system: &mut PressureSystem,
    fields: &Fields,
    fluid_cells: &[u32],
    sub_cell: bool,
) {
    let rows = Rows {
        diag: &mut system.diag,
        inv_diag: &mut system.inv_diag,
        rhs: &mut system.rhs,
        base: 0,
    };
    assemble_into(rows, fields, fluid_cells, sub_cell);
}

/// A stretch of the system's vectors: grid cells `base..base + diag.len()`.
pub(super) struct Rows<'a> {
    pub diag: &'a mut [f32],
    pub inv_diag: &'a mut [f32],
    pub rhs: &'a mut [f32],
    pub base: usize,
}

/// What `assemble` (the whole system at once, for the tests) does, into a stretch of the system
/// that holds every cell of `fluid_cells`, so that stretches that do not overlap are assembled at
/// once (each cell's row is its own).
pub(super) fn assemble_into(rows: Rows, fields: &Fields, fluid_cells: &[u32], sub_cell: bool) {
    // With no rest density the surface fraction is 1, whose weight `1/1` the cell-centre
    // surface gives too.
    let sub_cell = sub_cell && fields.rest_density > 0.0;
    let Rows {
        diag,
        inv_diag,
        rhs,
        base,
    } = rows;
    for run in runs(fluid_cells) {
        let lo = run.start;
        let at = run.start - base..run.end - base;
        let out = (
            &mut diag[at.clone()],
            &mut inv_diag[at.clone()],
            &mut rhs[at],
        );
        if sub_cell {
            assemble_sub_cell(out.0, out.1, out.2, fields, lo);
        } else {
            assemble_cell_centre(out.0, out.1, out.2, fields, lo);
        }
    }
}

avx2_twins! {
    /// [`run_body`] with the surface at the air cell's centre, eight wide where the CPU can.
    fn assemble_cell_centre / assemble_cell_centre_avx2 = run_body::<false>(
        diag: &mut [f32], inv_diag: &mut [f32], rhs: &mut [f32], fields: &Fields, lo: usize
    );
    /// [`run_body`] with the sub-cell surface, eight wide where the CPU can.
    fn assemble_sub_cell / assemble_sub_cell_avx2 = run_body::<true>(
        diag: &mut [f32], inv_diag: &mut [f32], rhs: &mut [f32], fields: &Fields, lo: usize
    );
}

/// One run of consecutive fluid cells starting at cell `lo`, one entry per cell in each output.
#[inline(always)]
fn run_body<const SUB_CELL: bool>(
    diag: &mut [f32],
    inv_diag: &mut [f32],
    rhs: &mut [f32],
    f: &Fields,
    lo: usize,
) {
    let n = diag.len();
    let (hi, nx) = (lo + n, f.nx);
    let (inv_diag, rhs) = (&mut inv_diag[..n], &mut rhs[..n]);
    let t = |from: usize| &f.types[from..from + n];
    let d = |from: usize| &f.density[from..from + n];
    let (tl, tr, td, tu) = (t(lo - 1), t(lo + 1), t(lo - nx), t(lo + nx));
    let (dc, dl, dr, dd, du) = (d(lo), d(lo - 1), d(lo + 1), d(lo - nx), d(lo + nx));
    let (u0, u1, v0, v1) = (
        &f.u[lo..hi],
        &f.u[lo + 1..hi + 1],
        &f.v[lo..hi],
        &f.v[lo + nx..hi + nx],
    );
    let rest = f.rest_density;
    for k in 0..n {
        // `surface_fraction`'s arithmetic, computed whether or not the neighbour is air; the
        // reference density comes from the neighbour on the far side.
        let weight = |t: CellType, dn: f32, far: CellType, d_far: f32| {
            if t == CellType::Solid {
                0.0
            } else if SUB_CELL && t == CellType::Air {
                1.0 / surface_fraction_of(dc[k], dn, surface_reference(far, d_far, rest))
            } else {
                1.0
            }
        };
        let sum = weight(tl[k], dl[k], tr[k], dr[k])
            + weight(tr[k], dr[k], tl[k], dl[k])
            + weight(td[k], dd[k], tu[k], du[k])
            + weight(tu[k], du[k], td[k], dd[k]);
        let target = if f.drift == 0.0 {
            0.0
        } else {
            drift_for(dc[k] / rest, f.drift)
        };
        let divergence = u1[k] - u0[k] + v1[k] - v0[k];
        let walled_in = sum == 0.0;
        diag[k] = sum;
        inv_diag[k] = if walled_in { 0.0 } else { 1.0 / sum };
        rhs[k] = if walled_in { 0.0 } else { target - divergence };
    }
}

/// Where obstacles cut faces ([`crate::sim::cut_faces`]): the cut operator of a system that
/// [`assemble_into`] built, and the rows of the cells by the obstacles made again with the open
/// shares; zeroes `pressure` at a cell that is left without an equation.
///
/// Away from the obstacles every face is whole, where the cut row is the voxelised one to the
/// bit (open shares of 1 and obstacle velocities of 0 change no sum), so the cut operator holds
/// only the rows of the obstacles' boxes, made again one by one.
/// Each neighbour's weight is as in [`run_body`] (0 through a solid, 1, or the ghost weight to
/// air); the voxelised diagonal (`system.diag`, the coarse levels' and MIC(0)'s) sums the
/// weights, the cut one ([`CutRow::diag`]) sums them times each face's open share. The right-hand side is the
/// drift target minus the cut divergence, whose flux through a face is its open share at the
/// face's velocity and the rest at the obstacle's. A cell whose every face is closed or solid
/// has no equation in either.
pub(super) fn assemble_cut_rows(
    system: &mut PressureSystem,
    f: &Fields,
    cut: &CutFaces,
    sub_cell: bool,
    pressure: &mut [f32],
) {
    let (nx, rest) = (f.nx, f.rest_density);
    let sub_cell = sub_cell && rest > 0.0;
    let rows = &mut system.cut.rows;
    rows.clear();
    let (t, d) = (f.types, f.density);
    for c in cut.box_cells(nx) {
        if t[c] != CellType::Fluid {
            continue;
        }
        // The neighbour's weight, the reference density coming from the cell beyond `c`.
        let weight = |nb: usize, far: usize| match t[nb] {
            CellType::Solid => 0.0,
            CellType::Air if sub_cell => {
                1.0 / surface_fraction_of(d[c], d[nb], surface_reference(t[far], d[far], rest))
            }
            _ => 1.0,
        };
        let shares = [
            cut.open_u[c],
            cut.open_u[c + 1],
            cut.open_v[c],
            cut.open_v[c + nx],
        ];
        let weights = [
            weight(c - 1, c + 1),
            weight(c + 1, c - 1),
            weight(c - nx, c + nx),
            weight(c + nx, c - nx),
        ];
        let voxel = ((weights[0] + weights[1]) + weights[2]) + weights[3];
        let open = ((weights[0] * shares[0] + weights[1] * shares[1]) + weights[2] * shares[2])
            + weights[3] * shares[3];
        if open == 0.0 {
            for v in [&mut system.diag, &mut system.inv_diag, &mut system.rhs] {
                v[c] = 0.0;
            }
            pressure[c] = 0.0;
            continue;
        }
        let target = if f.drift == 0.0 {
            0.0
        } else {
            drift_for(d[c] / rest, f.drift)
        };
        let divergence = cut.divergence(f.u, f.v, nx, c);
        system.diag[c] = voxel;
        system.inv_diag[c] = 1.0 / voxel;
        system.rhs[c] = target - divergence;
        rows.push(CutRow {
            cell: c as u32,
            open: shares,
            diag: open,
            inv_diag: 1.0 / open,
        });
    }
    // Two obstacles' boxes may overlap.
    rows.sort_unstable_by_key(|r| r.cell);
    rows.dedup_by_key(|r| r.cell);
}

#[cfg(test)]
/// A grid of every neighbourhood: walls, an obstacle, scattered air and fluid, a walled-in
/// fluid cell, densities from empty to compressed, and random face velocities.
fn mixed_grid() -> crate::sim::MacGrid {
    use crate::sim::MacGrid;
    let (nx, ny) = (37, 23);
    let mut g = MacGrid::new(nx, ny, 0.1);
    g.rest_density = 2.5;
    let mut seed = 7u32;
    let mut next = || {
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (seed >> 8) as f32 / (1u32 << 24) as f32
    };
    for j in 0..ny {
        for i in 0..nx {
            let c = i + j * nx;
            let wall = i == 0 || j == 0 || i == nx - 1 || j == ny - 1;
            let r = next();
            g.cell_type[c] = if wall || r < 0.1 {
                CellType::Solid
            } else if r < 0.3 {
                CellType::Air
            } else {
                CellType::Fluid
            };
            g.density[c] = 4.0 * next();
        }
    }
    // One fluid cell walled in on every side.
    let c = 5 + 5 * nx;
    for n in [c - 1, c + 1, c - nx, c + nx] {
        g.cell_type[n] = CellType::Solid;
    }
    g.cell_type[c] = CellType::Fluid;
    for x in g.u.iter_mut().chain(g.v.iter_mut()) {
        *x = 2.0 * next() - 1.0;
    }
    g.fluid_cells = (0..g.len() as u32)
        .filter(|&c| g.cell_type[c as usize] == CellType::Fluid)
        .collect();
    g
}

#[cfg(test)]
mod tests {
    use super::super::{DRIFT_DEAD_BAND, surface_fraction};
    use super::*;
    use crate::sim::MacGrid;

    /// The system cell by cell, as the projection assembled it before the runs.
    fn cell_by_cell(grid: &MacGrid, drift: f32, sub_cell: bool) -> PressureSystem {
        let (n, nx) = (grid.len(), grid.nx);
        let mut s = PressureSystem {
            nx,
            diag: vec![0.0; n],
            inv_diag: vec![0.0; n],
            rhs: vec![0.0; n],
            ..Default::default()
        };
        let types = &grid.cell_type;
        let weight = |c: usize, n: usize| match types[n] {
            CellType::Solid => 0.0,
            CellType::Air if sub_cell => 1.0 / surface_fraction(grid, c, n),
            _ => 1.0,
        };
        for &c in &grid.fluid_cells {
            let c = c as usize;
            let diag = weight(c, c - 1) + weight(c, c + 1) + weight(c, c - nx) + weight(c, c + nx);
            if diag == 0.0 {
                continue;
            }
            let target = if drift == 0.0 {
                0.0
            } else {
                let excess = grid.density[c] / grid.rest_density - 1.0 - DRIFT_DEAD_BAND;
                if excess > 0.0 { drift * excess } else { 0.0 }
            };
            s.diag[c] = diag;
            s.rhs[c] = target - grid.divergence(c);
            s.inv_diag[c] = 1.0 / diag;
        }
        s
    }

    #[test]
    fn runs_assemble_the_same_bits_as_cell_by_cell_on_every_kernel() {
        let grid = mixed_grid();
        for sub_cell in [false, true] {
            for drift in [0.0, 0.7] {
                let expected = cell_by_cell(&grid, drift, sub_cell);
                let fields = Fields {
                    types: &grid.cell_type,
                    density: &grid.density,
                    u: &grid.u,
                    v: &grid.v,
                    nx: grid.nx,
                    rest_density: grid.rest_density,
                    drift,
                };
                let fresh = || PressureSystem {
                    nx: grid.nx,
                    diag: vec![0.0; grid.len()],
                    inv_diag: vec![0.0; grid.len()],
                    rhs: vec![0.0; grid.len()],
                    ..Default::default()
                };
                let mut got = fresh();
                assemble(&mut got, &fields, &grid.fluid_cells, sub_cell);
                // The portable loop alone, whatever this CPU has.
                let mut portable = fresh();
                for &c in &grid.fluid_cells {
                    let c = c as usize;
                    let (d, i, r) = (
                        &mut portable.diag[c..c + 1],
                        &mut portable.inv_diag[c..c + 1],
                        &mut portable.rhs[c..c + 1],
                    );
                    if sub_cell {
                        run_body::<true>(d, i, r, &fields, c);
                    } else {
                        run_body::<false>(d, i, r, &fields, c);
                    }
                }
                for s in [&got, &portable] {
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(
                        bits(&s.diag),
                        bits(&expected.diag),
                        "diag, sub-cell {sub_cell}"
                    );
                    assert_eq!(bits(&s.inv_diag), bits(&expected.inv_diag), "1/diag");
                    assert_eq!(bits(&s.rhs), bits(&expected.rhs), "rhs, drift {drift}");
                }
                let c = 5 + 5 * grid.nx;
                assert_eq!((got.diag[c], got.rhs[c]), (0.0, 0.0), "walled-in cell");
                assert!(got.diag.iter().any(|&d| d > 0.0 && d.fract() != 0.0) == sub_cell);
            }
        }
    }
}
