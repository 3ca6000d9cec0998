//! Solver parameters: one documented struct instead of a dozen positional arguments.
//!
//! Müller's Ten Minute Physics #18 `simulate()` takes eleven positional arguments; here every knob
//! lives in [`FluidParams`], documented with what raising or lowering it does, and
//! [`FluidParams::validate`] rejects nonsense before it can reach the solver.

use glam::Vec2;
use std::fmt;

/// Standard gravity, m/s².
pub const STANDARD_GRAVITY: f32 = 9.81;

/// Smallest [`FluidParams::separation_distance`]: closer, and separation no longer stops
/// the clumping it is there for.
pub const MIN_SEPARATION_DISTANCE: f32 = 0.5;

/// Largest [`FluidParams::separation_distance`]: the particle diameter, which the particle
/// hash's cells (2.2 radii) are sized to cover.
pub const MAX_SEPARATION_DISTANCE: f32 = 1.0;

/// How velocities move from the grid back to the particles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Transfer {
    /// The PIC/FLIP blend of Zhu & Bridson 2005, weighted by [`FluidParams::flip_ratio`].
    #[default]
    Flip,
    /// Affine particle-in-cell (Jiang et al. 2015): each particle carries a velocity gradient, so
    /// rotation survives the round trip without FLIP's noise. Ignores `flip_ratio`.
    Apic,
}

/// How the particles move over a sub-step ([`super::advection`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Advection {
    /// Forward Euler with each particle's own velocity, `x += v·dt` (Müller's #18): first order
    /// in time, so a particle on a curved path drifts off it by `O(dt²)` a sub-step.
    #[default]
    Euler,
    /// The midpoint rule through the last projection's grid velocity: half a sub-step with the
    /// particle's own velocity to the midpoint, then the whole sub-step with the divergence-free
    /// grid velocity there. Second order in time, one grid sample per particle.
    Midpoint,
}

/// The linear solver behind the pressure projection.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum PressureSolver {
    /// Gauss–Seidel with over-relaxation and a fixed iteration count (the seed thesis and Müller's
    /// method). Cheap per iteration, but leaves divergence behind when the count is low.
    Sor,
    /// Conjugate gradient with a MIC(0) preconditioner (Bridson, *Fluid Simulation for Computer
    /// Graphics*, ch. 5), warm-started and iterated to a relative tolerance.
    #[default]
    Pcg,
}

/// What [`PressureSolver::Pcg`] preconditions with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Preconditioner {
    /// A geometric multigrid V-cycle (McAdams, Sifakis & Teran 2010): a nearly flat iteration
    /// count at any resolution, and parallel.
    #[default]
    Multigrid,
    /// Modified incomplete Cholesky (Bridson, §5.4): cheap to build, serial, more iterations.
    Mic0,
}

/// Everything the FLIP step needs besides the grid and the particles.
#[derive(Clone, Debug, PartialEq)]
pub struct FluidParams {
    /// Gravity vector in m/s². The sloshing mode tilts it. Default: `(0, -9.81)`.
    pub gravity: Vec2,
    /// PIC/FLIP blend: 0 is pure PIC (stable, viscous), 1 is pure FLIP (lively, noisy).
    /// Default: `0.9`.
    pub flip_ratio: f32,
    /// Grid-to-particle transfer. Default: [`Transfer::Flip`].
    pub transfer: Transfer,
    /// How particles move over a sub-step. [`Advection::Midpoint`] keeps the tank's volume and,
    /// with APIC, a sloshing wave's amplitude better than Euler, but with PIC/FLIP still water
    /// moves a little more (see [`super::advection`]); scene files choose it (`advection`).
    /// Default: [`Advection::Euler`].
    pub advection: Advection,
    /// Pressure solver. Default: [`PressureSolver::Pcg`].
    pub solver: PressureSolver,
    /// Fixed iteration count for [`PressureSolver::Sor`]; more iterations, less divergence.
    /// Default: `50`.
    pub sor_iterations: u32,
    /// SOR over-relaxation factor in (0, 2); 1 is plain Gauss–Seidel, 1.9 converges fastest on
    /// the tank. Default: `1.9`.
    pub over_relaxation: f32,
    /// Relative residual (max norm against the right-hand side) at which [`PressureSolver::Pcg`]
    /// stops. Lower is more incompressible and slower. At `1e-2` the tank keeps about 40× less
    /// divergence than 50 SOR sweeps for about the same time (`flipbox bench`). Default: `1e-2`.
    pub tolerance: f32,
    /// Iteration cap for [`PressureSolver::Pcg`]. Default: `200`.
    pub max_iterations: u32,
    /// Preconditioner of [`PressureSolver::Pcg`]. Default: [`Preconditioner::Multigrid`].
    pub preconditioner: Preconditioner,
    /// Particle separation passes per 1/60 s of simulated time (Müller #18 runs them once a
    /// 60 Hz frame), spread over the step's sub-steps ([`super::step::separation_passes`]);
    /// `0` switches separation off, which lets particles clump. Default: `2`.
    pub separation_iterations: u32,
    /// Distance, as a share of the particle diameter, below which separation pushes a pair
    /// apart, in [0.5, 1]. At 1 (Müller #18's) water packed at its rest density cannot be
    /// disordered without touching pairs: the hexagonal packing the scenes start in fills 91%
    /// of the plane, random close packing of disks only about 82%. Once the lattice breaks
    /// up, separation then pushes every step, and those pushes (moves without a velocity)
    /// shake the sub-cell free surface and drain waves. At 0.9 the rest density fills 73% of
    /// the plane as counted by the pushes, below random close packing, so separation acts only
    /// on real clumps. Scene files choose it (`separation_distance`). Default: `1.0`.
    pub separation_distance: f32,
    /// Push compressed regions apart in the pressure solve (drift compensation, Müller #18), so
    /// that the fluid keeps its volume over long runs. Default: `true`.
    pub drift_compensation: bool,
    /// Place the free surface inside its cell (ghost fluid, Gibou et al. 2002), from where the
    /// particle density falls to half the rest density, instead of at the air cell's centre.
    /// Scene files choose it (`surface`). Default: `false`.
    pub sub_cell_surface: bool,
    /// Let obstacles moved by hand or fixed cut the grid's faces (Batty, Bertails & Bridson
    /// 2007, [`super::cut_faces`]): the pressure solve weights each face by the share of it
    /// outside the obstacle, so the obstacle is a circle to the grid instead of the staircase
    /// of cells whose centres it holds. Free bodies stay voxelised. Default: `false`.
    pub cut_solid_faces: bool,
    /// How much of a cell's excess density drift compensation removes per step; higher corrects
    /// faster but can jitter. Default: `1.0`.
    pub drift_stiffness: f32,
    /// Largest distance, in cells, any particle or obstacle may travel in one sub-step; a step is
    /// split only when this is exceeded. FLIP tolerates about 5 (Bridson, §7): separation and
    /// collisions keep fast particles out of solids, and the benchmark shows the same volume,
    /// still-water and dam-break errors at 5 as at 1, for a third of the sub-steps. Default: `5.0`.
    pub max_cfl: f32,
    /// Cap on sub-steps per step, so a huge `dt` degrades rather than stalls. Default: `10`.
    pub max_substeps: u32,
    /// Run the grid part of the step (transfers and projection); off, particles only fall and
    /// collide (the seed's performance comparison mode). Default: `true`.
    pub fluid_solve: bool,
    /// Run particle separation and collisions; off, particles are only clamped to the tank (the
    /// seed's comparison mode). Default: `true`.
    pub collisions: bool,
}

impl Default for FluidParams {
    fn default() -> Self {
        Self {
            gravity: Vec2::new(0.0, -STANDARD_GRAVITY),
            flip_ratio: 0.9,
            transfer: Transfer::Flip,
            advection: Advection::Euler,
            solver: PressureSolver::Pcg,
            sor_iterations: 50,
            over_relaxation: 1.9,
            tolerance: 1e-2,
            max_iterations: 200,
            preconditioner: Preconditioner::Multigrid,
            separation_iterations: 2,
            separation_distance: 1.0,
            drift_compensation: true,
            sub_cell_surface: false,
            cut_solid_faces: false,
            drift_stiffness: 1.0,
            max_cfl: 5.0,
            max_substeps: 10,
            fluid_solve: true,
            collisions: true,
        }
    }
}

/// Why a parameter set was rejected.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamError {
    /// The offending field.
    pub field: &'static str,
    /// What was wrong with it.
    pub reason: String,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid {}: {}", self.field, self.reason)
    }
}

impl std::error::Error for ParamError {}

pub(crate) fn check(
    ok: bool,
    field: &'static str,
    reason: impl FnOnce() -> String,
) -> Result<(), ParamError> {
    if ok {
        Ok(())
    } else {
        Err(ParamError {
            field,
            reason: reason(),
        })
    }
}

pub(crate) fn check_range(
    field: &'static str,
    value: f32,
    lo: f32,
    hi: f32,
) -> Result<(), ParamError> {
    check(
        value.is_finite() && value >= lo && value <= hi,
        field,
        || format!("{value} is not a number in [{lo}, {hi}]"),
    )
}

impl FluidParams {
    /// Rejects values the solver cannot work with, naming the field and the accepted range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check(
            self.gravity.is_finite() && self.gravity.length() <= 1000.0,
            "gravity",
            || format!("{:?} must be finite and at most 1000 m/s²", self.gravity),
        )?;
        check_range("flip_ratio", self.flip_ratio, 0.0, 1.0)?;
        check(self.sor_iterations <= 100_000, "sor_iterations", || {
            format!("{} is more than 100000", self.sor_iterations)
        })?;
        check(
            self.over_relaxation.is_finite()
                && self.over_relaxation > 0.0
                && self.over_relaxation < 2.0,
            "over_relaxation",
            || format!("{} must lie in (0, 2)", self.over_relaxation),
        )?;
        check(
            self.tolerance.is_finite() && self.tolerance > 0.0 && self.tolerance < 1.0,
            "tolerance",
            || format!("{} must lie in (0, 1)", self.tolerance),
        )?;
        check(
            (1..=100_000).contains(&self.max_iterations),
            "max_iterations",
            || format!("{} must lie in [1, 100000]", self.max_iterations),
        )?;
        check(
            self.separation_iterations <= 100,
            "separation_iterations",
            || format!("{} is more than 100", self.separation_iterations),
        )?;
        check_range(
            "separation_distance",
            self.separation_distance,
            MIN_SEPARATION_DISTANCE,
            MAX_SEPARATION_DISTANCE,
        )?;
        check_range("drift_stiffness", self.drift_stiffness, 0.0, 10.0)?;
        check(
            self.max_cfl.is_finite() && self.max_cfl >= 0.1 && self.max_cfl <= 100.0,
            "max_cfl",
            || format!("{} must lie in [0.1, 100]", self.max_cfl),
        )?;
        check(
            (1..=1000).contains(&self.max_substeps),
            "max_substeps",
            || format!("{} must lie in [1, 1000]", self.max_substeps),
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        assert_eq!(FluidParams::default().validate(), Ok(()));
    }

    #[test]
    fn nonsense_is_rejected_with_the_field_named() {
        let cases: Vec<(&str, FluidParams)> = vec![
            (
                "flip_ratio",
                FluidParams {
                    flip_ratio: 1.5,
                    ..Default::default()
                },
            ),
            (
                "flip_ratio",
                FluidParams {
                    flip_ratio: f32::NAN,
                    ..Default::default()
                },
            ),
            (
                "gravity",
                FluidParams {
                    gravity: Vec2::new(f32::NAN, 0.0),
                    ..Default::default()
                },
            ),
            (
                "over_relaxation",
                FluidParams {
                    over_relaxation: 2.0,
                    ..Default::default()
                },
            ),
            (
                "tolerance",
                FluidParams {
                    tolerance: 0.0,
                    ..Default::default()
                },
            ),
            (
                "separation_distance",
                FluidParams {
                    separation_distance: 0.3,
                    ..Default::default()
                },
            ),
            (
                "separation_distance",
                FluidParams {
                    separation_distance: f32::NAN,
                    ..Default::default()
                },
            ),
            (
                "max_substeps",
                FluidParams {
                    max_substeps: 0,
                    ..Default::default()
                },
            ),
            (
                "max_cfl",
                FluidParams {
                    max_cfl: -1.0,
                    ..Default::default()
                },
            ),
        ];
        for (field, params) in cases {
            let err = params.validate().expect_err(field);
            assert_eq!(err.field, field);
            assert!(err.to_string().contains(field));
        }
    }
}
