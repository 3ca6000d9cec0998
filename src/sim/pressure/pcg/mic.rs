//! MIC(0), the modified incomplete Cholesky preconditioner (Bridson, *Fluid Simulation for
//! Computer Graphics*, 2nd ed., §5.4): a factor built row by row over the fluid cells, and the
//! forward and backward triangular solves that apply it. Both are serial by nature, which is
//! why the multigrid V-cycle is the default.

use crate::sim::pressure::PressureSystem;

/// Tuning constant τ: how much of the dropped fill MIC(0) adds back to the diagonal.
const TUNING: f32 = 0.97;
/// Safety σ: below `σ·diag` a pivot falls back to the diagonal.
const SAFETY: f32 = 0.25;

/// MIC(0) factor: `precon[c] = 1/√e_c`, zero outside the fluid.
pub(super) fn build_preconditioner(
    system: &PressureSystem,
    fluid_cells: &[u32],
    precon: &mut [f32],
) {
    let nx = system.nx;
    let fluid = |c: usize| system.diag[c] > 0.0;
    for &c in fluid_cells {
        let c = c as usize;
        let diag = system.diag[c];
        if diag == 0.0 {
            continue;
        }
        // Off-diagonals are −1 between fluid cells, so (A⁺·precon)² is precon².
        let left = if fluid(c - 1) { precon[c - 1] } else { 0.0 };
        let below = if fluid(c - nx) { precon[c - nx] } else { 0.0 };
        let left_up = if fluid(c - 1 + nx) { left * left } else { 0.0 };
        let below_right = if fluid(c - nx + 1) {
            below * below
        } else {
            0.0
        };
        let mut e = diag - left * left - below * below - TUNING * (left_up + below_right);
        if e < SAFETY * diag {
            e = diag;
        }
        precon[c] = 1.0 / e.sqrt();
    }
}

/// `z ← M⁻¹·r` by a forward then a backward triangular solve, in place in `z`; returns `z·r`.
pub(super) fn apply_preconditioner(
    system: &PressureSystem,
    fluid_cells: &[u32],
    precon: &[f32],
    r: &[f32],
    z: &mut [f32],
) -> f64 {
    let nx = system.nx;
    // `precon` and `z` are zero outside the fluid, so non-fluid neighbours drop out.
    for &c in fluid_cells {
        let c = c as usize;
        let t = r[c] + precon[c - 1] * z[c - 1] + precon[c - nx] * z[c - nx];
        z[c] = t * precon[c];
    }
    let mut zr = 0.0f64;
    for &c in fluid_cells.iter().rev() {
        let c = c as usize;
        let v = (z[c] + precon[c] * (z[c + 1] + z[c + nx])) * precon[c];
        z[c] = v;
        zr += v as f64 * r[c] as f64;
    }
    zr
}
