//! # flipbox
//!
//! An interactive 2D FLIP water sandbox on Bevy. The FLIP step in seven lines:
//!
//! 1. **integrate**: advect particles with their velocity, then add gravity;
//! 2. **separate**: push overlapping particles apart (Müller, Ten Minute Physics #18);
//! 3. **collide**: walls and obstacles; obstacles are solid cells with moving faces;
//! 4. **particles → grid**: splat velocities onto the staggered MAC grid (Zhu & Bridson 2005);
//! 5. **density**: particles per cell, for drift compensation;
//! 6. **project**: pressure solve (SOR, or CG preconditioned with a multigrid V-cycle after
//!    McAdams, Sifakis & Teran 2010, or with Bridson's MIC(0)) makes the grid velocity
//!    divergence-free;
//! 7. **grid → particles**: PIC/FLIP blend, or APIC (Jiang et al. 2015).
//!
//! Every sub-step ends by removing particles that went NaN or infinite (counted and reported,
//! never parked), and the collision stage counts leaks and tunnelling *before* it repairs them.
//!
//! ## Modules
//! - [`sim`]: the Bevy-free numerical core (glam and rand only), on plain slices.
//! - [`fluid`]: [`fluid::FluidPlugin`], particles and obstacles as entities, the stages as
//!   chained systems in `FixedUpdate`; runs under `MinimalPlugins`.
//! - [`sandbox`]: [`sandbox::SandboxPlugin`], the window: particle quads, input, egui panel.
//! - [`pacing`]: how far one frame may catch up, so heavy scenes slow down instead of freezing.
//! - [`record`]: clips of the tank view as GIFs, at a fixed interval of simulated time.
//! - [`cli`]: the headless `run` subcommand.

pub mod cli;
pub mod fluid;
pub mod input;
pub mod pacing;
pub mod record;
pub mod render;
pub mod sandbox;
pub mod scene_file;
pub mod sim;
pub mod ui;

/// The names most users need.
pub mod prelude {
    pub use crate::fluid::{
        FluidDiagnostics, FluidInput, FluidPlugin, FluidSettings, FluidSystems, ObstacleBody,
        Particle, Position, SceneSettings, SloshSettings, StepControl, Velocity,
    };
    pub use crate::sandbox::SandboxPlugin;
    pub use crate::sim::{SceneKind, Simulation};
}
