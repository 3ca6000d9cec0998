//! Successive over-relaxation: Gauss–Seidel with an over-relaxation factor ω and a fixed number
//! of sweeps, the solver of the seed thesis and of Müller's Ten Minute Physics #18.
//!
//! Müller relaxes the divergence of each cell directly on the face velocities; that is the same
//! Gauss–Seidel iteration on the pressure Poisson system written in other variables, so here it
//! is written on the system that [`super::project`] builds, which lets both solvers share it.

use super::PressureSystem;

/// Runs `iterations` SOR sweeps from a zero pressure over the fluid cells, in row-major order.
pub fn solve_sor(
    system: &PressureSystem,
    pressure: &mut [f32],
    fluid_cells: &[u32],
    iterations: u32,
    omega: f32,
) {
    for &c in fluid_cells {
        pressure[c as usize] = 0.0;
    }
    for _ in 0..iterations {
        for &c in fluid_cells {
            let c = c as usize;
            let diag = system.diag[c];
            if diag == 0.0 {
                continue;
            }
            let sum = system.neighbour_sum(pressure, c);
            let gs = (system.rhs[c] + sum) / diag;
            pressure[c] += omega * (gs - pressure[c]);
        }
    }
}
