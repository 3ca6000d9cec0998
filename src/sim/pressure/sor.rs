//! Successive over-relaxation: Gauss–Seidel with an over-relaxation factor ω and a fixed number
//! of sweeps, the solver of the seed thesis and of Müller's Ten Minute Physics #18.
//!
//! Müller relaxes the divergence of each cell directly on the face velocities; that is the same
//! Gauss–Seidel iteration on the pressure Poisson system written in other variables, so here it
//! is written on the system that [`super::project`] builds, which lets both solvers share it.
//!
//! The sweep is in red-black (checkerboard) order: a red cell's four neighbours are all black, so
//! updating every red cell and then every black cell is still Gauss–Seidel, but no update waits
//! for the one before it. A row-order sweep is bound by that latency; red-black runs 2.5× faster
//! on one core (tank, resolution 100: 2.6 ms instead of 6.4 ms for 50 sweeps). It stays on one
//! thread: a half-sweep is ~13 µs of work, less than handing it to a thread pool costs.

use super::{PressureSystem, RowWalk};

/// Updates the cells of one colour.
fn sweep(system: &PressureSystem, pressure: &mut [f32], cells: &[u32], omega: f32) {
    let nx = system.nx;
    if !system.cut.rows.is_empty() {
        // Where obstacles cut faces, each neighbour of a cut row counts by its face's open
        // share; the rows are in index order, as the cells are.
        let mut rows = RowWalk::new(&system.cut.rows);
        for &c in cells {
            let c = c as usize;
            let (sum, inv) = match rows.at(c) {
                Some(row) => (row.neighbour_sum(pressure, nx), row.inv_diag),
                None => (
                    pressure[c - 1] + pressure[c + 1] + pressure[c - nx] + pressure[c + nx],
                    system.inv_diag[c],
                ),
            };
            let gs = (system.rhs[c] + sum) * inv;
            pressure[c] += omega * (gs - pressure[c]);
        }
        return;
    }
    for &c in cells {
        let c = c as usize;
        let sum = pressure[c - 1] + pressure[c + 1] + pressure[c - nx] + pressure[c + nx];
        let gs = (system.rhs[c] + sum) * system.inv_diag[c];
        pressure[c] += omega * (gs - pressure[c]);
    }
}

/// Runs `iterations` red-black SOR sweeps from a zero pressure over the fluid cells.
pub fn solve_sor(system: &PressureSystem, pressure: &mut [f32], iterations: u32, omega: f32) {
    for &c in system.red.iter().chain(&system.black) {
        pressure[c as usize] = 0.0;
    }
    for _ in 0..iterations {
        sweep(system, pressure, &system.red, omega);
        sweep(system, pressure, &system.black, omega);
    }
}
