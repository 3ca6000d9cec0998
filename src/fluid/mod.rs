//! The FLIP step inside Bevy: particles as entities, the stages as systems in `FixedUpdate`.
//!
//! Physics runs at a fixed rate (default 60 Hz) whatever the frame rate: the thesis this grew
//! from stepped once per frame and fell apart below 60 FPS. Each fixed step runs
//!
//! ```text
//! FixedUpdate:   FluidSystems::ApplyInput → Prepare → Step → Diagnose
//! FluidSubstep:  FluidSubstepSystems::Integrate → Sort → Separate → Collide → ToGrid
//!                → Density → Project → Couple → ToParticles → Cull
//!                (run n times by Step, n from CFL)
//! ```
//!
//! one small system per stage, each calling the matching [`crate::sim::step`] function on the
//! particle component slices. Input is gathered outside the fixed loop into [`FluidInput`] and
//! consumed here, so no click or drag is missed or doubled (Bevy issue #6183).
//!
//! [`FluidPlugin`] needs nothing beyond `MinimalPlugins`, so the headless tests and the CLI run
//! exactly the code the sandbox runs.

mod components;
mod diagnostics;
mod input;
mod save;
mod scene;
mod settings;
mod stages;

pub use components::{AffineVelocity, ObstacleBody, Particle, Position, Velocity};
pub use diagnostics::{FluidDiagnostics, HISTORY_LEN};
pub use input::{BodyRequest, EraseRequest, FluidInput, SpawnRequest, WallEdit};
pub use save::{SaveOutcome, SaveRequest, current_spec};
pub use scene::{FluidGrid, LoadedScene, SceneFileState, SimClock, reload_scene, wait_for_scene};
pub use settings::{
    FluidMessages, FluidSettings, MAX_PARTICLE_CAP, SceneSettings, SceneSource, SloshSettings,
    StepControl,
};
pub use stages::{ActiveParams, SubstepPlan, particle_slices};

use bevy::app::TaskPoolThreadAssignmentPolicy;
use bevy::ecs::schedule::ScheduleLabel;
use bevy::prelude::*;

/// The fixed-step pipeline, in order.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FluidSystems {
    /// Scene (re)loading, spawning, erasing and obstacle dragging from [`FluidInput`].
    ApplyInput,
    /// Settings → solver parameters, gravity tilt, sub-step plan.
    Prepare,
    /// Runs [`FluidSubstep`] until the step is covered (each sub-step plans the rest).
    Step,
    /// Measures the step into [`FluidDiagnostics`].
    Diagnose,
}

/// The stages of one sub-step, in order.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FluidSubstepSystems {
    /// Plan the rest of the step from the velocities now, and start this sub-step.
    Plan,
    /// Advection and gravity.
    Integrate,
    /// Reorder particles into cell order (and build the neighbour hash).
    Sort,
    /// Particle separation.
    Separate,
    /// Walls and obstacles.
    Collide,
    /// Particles → grid.
    ToGrid,
    /// Particle density.
    Density,
    /// Pressure projection.
    Project,
    /// The pressure and gravity on free bodies (two-way coupling).
    Couple,
    /// Grid → particles.
    ToParticles,
    /// Remove particles that went non-finite, before anything reads them.
    Cull,
}

/// Schedule of one sub-step; [`FluidSystems::Step`] runs it until the fixed step is covered.
#[derive(ScheduleLabel, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FluidSubstep;

/// The simulation, headless: resources, the fixed-step chain and the sub-step schedule.
pub struct FluidPlugin {
    /// Fixed steps per second. Default: `60`.
    pub rate_hz: f64,
}

impl Default for FluidPlugin {
    fn default() -> Self {
        Self { rate_hz: 60.0 }
    }
}

impl Plugin for FluidPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Time::<Fixed>::from_hz(self.rate_hz))
            .init_resource::<FluidSettings>()
            .init_resource::<SceneSettings>()
            .init_resource::<SloshSettings>()
            .init_resource::<StepControl>()
            .init_resource::<FluidMessages>()
            .init_resource::<FluidInput>()
            .init_resource::<FluidDiagnostics>()
            .init_resource::<SimClock>()
            .init_resource::<ActiveParams>()
            .init_resource::<SubstepPlan>()
            .init_schedule(FluidSubstep)
            .configure_sets(
                FixedUpdate,
                (
                    FluidSystems::ApplyInput,
                    FluidSystems::Prepare,
                    FluidSystems::Step,
                    FluidSystems::Diagnose,
                )
                    .chain(),
            )
            .configure_sets(
                FixedUpdate,
                (
                    FluidSystems::Prepare,
                    FluidSystems::Step,
                    FluidSystems::Diagnose,
                )
                    .run_if(stepping),
            )
            .configure_sets(
                FluidSubstep,
                (
                    FluidSubstepSystems::Plan,
                    FluidSubstepSystems::Integrate,
                    FluidSubstepSystems::Sort,
                    FluidSubstepSystems::Separate,
                    FluidSubstepSystems::Collide,
                    FluidSubstepSystems::ToGrid,
                    FluidSubstepSystems::Density,
                    FluidSubstepSystems::Project,
                    FluidSubstepSystems::Couple,
                    FluidSubstepSystems::ToParticles,
                    FluidSubstepSystems::Cull,
                )
                    .chain(),
            );
        scene::plugin(app);
        save::plugin(app);
        input::plugin(app);
        stages::plugin(app);
        diagnostics::plugin(app);
    }
}

/// Bevy's task pools with the compute pool on every core.
///
/// Bevy's default keeps a quarter of the threads each for I/O and async compute, which on a
/// two-core machine leaves the compute pool a single thread and the stages no parallelism. The
/// simulation is this app's only heavy work, so compute gets all cores.
pub fn task_pool_plugin() -> TaskPoolPlugin {
    task_pool_plugin_with(None)
}

/// [`task_pool_plugin`] with the compute pool at `threads` (all cores when `None`), for the
/// scaling measurements.
pub fn task_pool_plugin_with(threads: Option<usize>) -> TaskPoolPlugin {
    let cores = threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let options = TaskPoolOptions {
        compute: TaskPoolThreadAssignmentPolicy {
            min_threads: cores,
            max_threads: cores,
            percent: 1.0,
            on_thread_spawn: None,
            on_thread_destroy: None,
        },
        ..default()
    };
    TaskPoolPlugin {
        task_pool_options: options,
    }
}

/// Whether this fixed step advances the simulation: not paused, or a single step was asked for.
pub fn stepping(control: Res<StepControl>, grid: Option<Res<FluidGrid>>) -> bool {
    grid.is_some() && (!control.paused || control.step_requests > 0)
}
