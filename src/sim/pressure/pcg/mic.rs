//! MIC(0), the modified incomplete Cholesky preconditioner (Bridson, *Fluid Simulation for
//! Computer Graphics*, 2nd ed., §5.4): a factor built row by row over the fluid cells, and the
//! forward and backward triangular solves that apply it. Both are serial by nature, which is
//! why the multigrid V-cycle is the default.
//!
//! Where obstacles cut faces the factor is built on the cut operator itself: each off-diagonal
//! is minus its face's open share ([`FaceShares`]) and a cut row's diagonal is its own, as in
//! Bridson's general form (his `Aplusi`, `Aplusj`). With every share 1 the arithmetic is the
//! voxelised factor's to the bit.

use crate::sim::pressure::PressureSystem;

/// Tuning constant τ: how much of the dropped fill MIC(0) adds back to the diagonal.
const TUNING: f32 = 0.97;
/// Safety σ: below `σ·diag` a pivot falls back to the diagonal.
const SAFETY: f32 = 0.25;

/// The open shares of every cell's left (`u`) and lower (`v`) face, and every cell's diagonal,
/// where obstacles cut faces: the cut operator as MIC(0) reads it, filled from the cut rows for
/// each projection (empty while no obstacle cuts faces).
#[derive(Clone, Debug, Default)]
pub struct FaceShares {
    u: Vec<f32>,
    v: Vec<f32>,
    diag: Vec<f32>,
}

impl FaceShares {
    /// From `system`'s cut rows, or empty while there are none.
    pub(super) fn fill(&mut self, system: &PressureSystem) {
        for v in [&mut self.u, &mut self.v, &mut self.diag] {
            v.clear();
        }
        if system.cut.rows.is_empty() {
            return;
        }
        let (n, nx) = (system.diag.len(), system.nx);
        self.u.resize(n, 1.0);
        self.v.resize(n, 1.0);
        self.diag.extend_from_slice(&system.diag);
        for row in &system.cut.rows {
            let c = row.cell as usize;
            // A face shared by two rows carries the same share in both.
            [self.u[c], self.u[c + 1], self.v[c], self.v[c + nx]] = row.open;
            self.diag[c] = row.diag;
        }
    }

    /// Whether obstacles cut faces (the vectors are filled).
    fn active(&self) -> bool {
        !self.diag.is_empty()
    }
}

/// MIC(0) factor: `precon[c] = 1/√e_c`, zero outside the fluid.
pub(super) fn build_preconditioner(
    system: &PressureSystem,
    shares: &FaceShares,
    fluid_cells: &[u32],
    precon: &mut [f32],
) {
    let nx = system.nx;
    let cut = shares.active();
    let fluid = |c: usize| system.diag[c] > 0.0;
    // Minus the off-diagonal through cell `c`'s left or lower face (1 between voxelised cells).
    let left_share = |c: usize| if cut { shares.u[c] } else { 1.0 };
    let lower_share = |c: usize| if cut { shares.v[c] } else { 1.0 };
    for &c in fluid_cells {
        let c = c as usize;
        if system.diag[c] == 0.0 {
            continue;
        }
        let diag = if cut { shares.diag[c] } else { system.diag[c] };
        let (wl, wb) = (left_share(c), lower_share(c));
        let left = if fluid(c - 1) {
            wl * precon[c - 1]
        } else {
            0.0
        };
        let below = if fluid(c - nx) {
            wb * precon[c - nx]
        } else {
            0.0
        };
        let left_up = if fluid(c - 1 + nx) {
            wl * lower_share(c - 1 + nx) * precon[c - 1] * precon[c - 1]
        } else {
            0.0
        };
        let below_right = if fluid(c - nx + 1) {
            wb * left_share(c - nx + 1) * precon[c - nx] * precon[c - nx]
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
    shares: &FaceShares,
    fluid_cells: &[u32],
    precon: &[f32],
    r: &[f32],
    z: &mut [f32],
) -> f64 {
    let nx = system.nx;
    let cut = shares.active();
    let left_share = |c: usize| if cut { shares.u[c] } else { 1.0 };
    let lower_share = |c: usize| if cut { shares.v[c] } else { 1.0 };
    // `precon` and `z` are zero outside the fluid, so non-fluid neighbours drop out.
    for &c in fluid_cells {
        let c = c as usize;
        let t = r[c]
            + left_share(c) * precon[c - 1] * z[c - 1]
            + lower_share(c) * precon[c - nx] * z[c - nx];
        z[c] = t * precon[c];
    }
    let mut zr = 0.0f64;
    for &c in fluid_cells.iter().rev() {
        let c = c as usize;
        let beyond = left_share(c + 1) * z[c + 1] + lower_share(c + nx) * z[c + nx];
        let v = (z[c] + precon[c] * beyond) * precon[c];
        z[c] = v;
        zr += v as f64 * r[c] as f64;
    }
    zr
}
