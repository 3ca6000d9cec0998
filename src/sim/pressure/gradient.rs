//! The pressure update: `u −= ∇p` on the faces the projection solved for.
//!
//! With the pressure scaled by `dt / (ρ·h)` (see [`super`]) the update of a face is the
//! difference of the pressures either side of it, through the ghost pressure where the far side
//! is air and the sub-cell surface is on (Gibou et al. 2002). Where obstacles cut faces
//! ([`crate::sim::cut_faces`]) a face they close whole takes their velocity instead.

use super::surface_fraction_in;
use crate::sim::parallel::{Executor, Job, SharedMut, chunk_bounds, split_from};
use crate::sim::{CellType, MacGrid};

/// Fluid cells from which the pressure gradient is cut into chunks for an executor whose
/// batches start within a microsecond ([`Executor::fine_grained`]); a task pool never gets it
/// (the pass takes about 0.1 ms at res 200).
pub(super) const GRADIENT_PARALLEL_FLUID: usize = 8_192;

/// `u −= ∇p` on every face between a fluid cell and a non-solid neighbour (through the ghost
/// pressure on faces to air when `sub_cell`).
///
/// Every face gets one update, from one cell: a fluid cell updates its left and lower faces
/// unless they are solid, and its right and upper faces where they lead to air (a face between
/// two fluid cells is the upper cell's or the right cell's). So the fluid cells can be cut into
/// chunks that run at once, with the same result.
pub(super) fn apply_pressure_gradient(grid: &mut MacGrid, sub_cell: bool, exec: &impl Executor) {
    let nx = grid.nx;
    let rest = grid.rest_density;
    let ghost = sub_cell && rest > 0.0;
    let (n_u, n_v) = (grid.u.len(), grid.v.len());
    // Each face is written by one fluid cell only (above), and each cell is in one chunk.
    let (u, v) = (SharedMut::new(&mut grid.u), SharedMut::new(&mut grid.v));
    let (pressure, t, density) = (&grid.pressure[..], &grid.cell_type[..], &grid.density[..]);
    let n = t.len();
    assert!(pressure.len() == n && density.len() == n && n_u >= n && n_v >= n);
    let to_air = |c: usize, a: usize, p: f32| {
        if ghost {
            p / surface_fraction_in(t, density, rest, c, a)
        } else {
            p
        }
    };
    let chunk = |cells: &[u32]| {
        for &c in cells {
            let c = c as usize;
            // Fluid cells lie inside the solid ring, so all four neighbours are in bounds.
            assert!(c >= nx && c + nx < n);
            let p = pressure[c];
            // SAFETY: `c + 1` and `c + nx` are below `n`, which is at most `n_u` and `n_v`
            // (asserted), and this cell is the only
            // writer of the faces it updates (see above).
            unsafe {
                let (u, v) = (u.ptr(), v.ptr());
                match t[c - 1] {
                    CellType::Solid => {}
                    CellType::Fluid => *u.add(c) -= p - pressure[c - 1],
                    CellType::Air => *u.add(c) -= to_air(c, c - 1, p),
                }
                if t[c + 1] == CellType::Air {
                    *u.add(c + 1) += to_air(c, c + 1, p);
                }
                match t[c - nx] {
                    CellType::Solid => {}
                    CellType::Fluid => *v.add(c) -= p - pressure[c - nx],
                    CellType::Air => *v.add(c) -= to_air(c, c - nx, p),
                }
                if t[c + nx] == CellType::Air {
                    *v.add(c + nx) += to_air(c, c + nx, p);
                }
            }
        }
    };
    let cells = &grid.fluid_cells[..];
    if cells.len() < split_from(exec, usize::MAX, GRADIENT_PARALLEL_FLUID) {
        chunk(cells);
        return;
    }
    let chunk = &chunk;
    let jobs: Vec<Job> = chunk_bounds(cells.len())
        .windows(2)
        .map(|w| {
            let part = &cells[w[0]..w[1]];
            Box::new(move || chunk(part)) as Job
        })
        .collect();
    exec.run(jobs);
}

/// After [`apply_pressure_gradient`] where obstacles cut faces: every face the obstacles close
/// whole that the gradient updated (one between two free cells, at least one of them fluid)
/// takes their velocity instead. A face that is partly open keeps the update: its open share
/// carries the water's velocity, and the divergence weighs it by that share.
pub(super) fn close_cut_faces(grid: &mut MacGrid) {
    let nx = grid.nx;
    let MacGrid {
        u,
        v,
        cell_type: t,
        cut,
        ..
    } = grid;
    let moved = |a: usize, b: usize| {
        let (ta, tb) = (t[a], t[b]);
        ta != CellType::Solid
            && tb != CellType::Solid
            && (ta == CellType::Fluid || tb == CellType::Fluid)
    };
    // Box cells are interior, so `c − 1` and `c − nx` are on the grid.
    for c in cut.box_cells(nx) {
        if cut.open_u[c] == 0.0 && moved(c - 1, c) {
            u[c] = cut.solid_u[c];
        }
        if cut.open_v[c] == 0.0 && moved(c - nx, c) {
            v[c] = cut.solid_v[c];
        }
    }
}
