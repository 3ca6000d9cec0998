//! The numerical core: a 2D FLIP/PIC/APIC water solver on a staggered grid.
//!
//! Bevy-free by design (glam and rand only): every stage works on plain slices of particle
//! positions and velocities, so the sandbox hands it ECS component slices without copying, and
//! the CLI and tests drive it directly.
//!
//! One step ([`step`]), after Zhu & Bridson 2005 and Müller's Ten Minute Physics #18:
//! 1. [`step::integrate`]: advection, then gravity (a vector: sloshing tilts it);
//! 2. [`step::sort`] then [`step::separate`]: reorder particles by cell ([`particle_hash`]), push
//!    overlapping ones apart ([`separation`]);
//! 3. [`step::collide`]: walls and obstacles, obstacles marked solid ([`boundary`]); counts the
//!    leaks and tunnelling it repairs, before repairing them;
//! 4. [`step::to_grid`]: splat velocities onto the MAC faces, type cells ([`transfer`]);
//! 5. [`step::update_density`]: particles per cell for drift compensation ([`density`]);
//! 6. [`step::project`]: divergence-free velocity ([`pressure`]: SOR, or PCG with a multigrid or
//!    MIC(0) preconditioner), then [`step::couple`]: its pressure and gravity on the free bodies
//!    ([`bodies`]);
//! 7. [`step::to_particles`]: PIC/FLIP blend or APIC back to the particles ([`transfer`]);
//!    then [`step::cull`] removes (and counts) any particle that went non-finite.
//!
//! [`cfl`] decides the sub-steps (from particle speed and from how fast anything closes on an
//! obstacle), [`diagnostics`] measures every step, [`scene`] builds the set-ups, [`sweep`]
//! scripts an obstacle drag, [`cpu`] says whether the AVX2 kernels can run, [`parallel`] cuts
//! stages into jobs for any thread pool, [`team`] runs the pressure solve's short kernels on
//! every core, and [`Simulation`] ties it together for headless use.
//!
//! # Accuracy
//! - The free surface is placed inside its cell, where the particle density falls to half the
//!   density of the water beside it (a ghost-fluid pressure boundary,
//!   [`pressure::surface_fraction`]).
//! - Faces between two air cells are not extrapolated; the grid-to-particle step renormalises
//!   over faces that touch fluid or solid, as Müller does. Particles at a thin splash see fewer
//!   faces and fall back on their own velocity.
//! - Obstacles are voxelised by default: a cell is solid when its centre is inside the circle,
//!   so the obstacle's grid shape is stair-stepped at the cell size. With
//!   [`FluidParams::cut_solid_faces`] the pressure solve sees the circle instead, through the
//!   open share of every face it cuts ([`cut_faces`], Batty et al. 2007). Particles collide with
//!   the true circle either way.
//! - SOR at a fixed iteration count leaves divergence that grows with resolution (the error
//!   shows as volume loss and bouncy water); PCG iterates to its tolerance instead.
//! - Drift compensation only pushes compressed cells apart; it never pulls sparse ones together.
//! - With the grid solve off (a comparison mode), water is a granular pile held up by two
//!   separation passes; it jitters at about `g·dt` instead of resting.

pub mod advection;
pub mod bodies;
pub mod boundary;
pub mod cfl;
pub mod cpu;
pub mod cut_faces;
pub mod density;
pub mod diagnostics;
pub mod emitter;
pub mod front;
pub mod grid;
pub mod lanes;
pub mod parallel;
pub mod params;
pub mod particle_hash;
pub mod pressure;
pub mod scene;
pub mod scene_spec;
pub mod separation;
pub mod simulation;
pub mod stability;
pub mod step;
pub mod sweep;
pub mod team;
pub mod transfer;
pub mod walls;

#[cfg(test)]
mod body_tests;
#[cfg(test)]
mod fault_tests;
#[cfg(test)]
mod physics_tests;
#[cfg(test)]
pub(crate) mod test_scenes;

pub use boundary::{BodyKind, Obstacle, Tank};
pub use diagnostics::{CSV_HEADER, StageTimes, StepDiagnostics};
pub use grid::{CellType, CutFaces, MacGrid};
pub use params::{Advection, FluidParams, ParamError, Preconditioner, PressureSolver, Transfer};
pub use particle_hash::ParticleHash;
pub use pressure::{PressureWorkspace, ProjectionStats};
pub use scene::{Scene, SceneKind, Slosh, SloshMode};
pub use scene_spec::{SceneError, SceneSpec};
pub use simulation::{Simulation, state_hash};
pub use step::FluidState;
pub use walls::Walls;
