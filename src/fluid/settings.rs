//! Settings as Resources: what the panel edits and the fixed systems read.
//!
//! Values that arrive out of range (from the panel, the CLI or a test) are clamped into range
//! with a message in [`FluidMessages`], never passed on to the solver.

use crate::sim::{
    self, Advection, FluidParams, Preconditioner, PressureSolver, SceneKind, SloshMode, Transfer,
};
use bevy::prelude::*;

/// Solver and physics settings.
#[derive(Resource, Reflect, Clone, Debug, PartialEq)]
#[reflect(Resource)]
pub struct FluidSettings {
    /// PIC/FLIP blend: 0 is pure PIC (viscous, stable), 1 pure FLIP (lively, noisy).
    /// Default: `0.9`.
    pub flip_ratio: f32,
    /// Use APIC (Jiang et al. 2015) instead of the PIC/FLIP blend. Default: `false`.
    pub apic: bool,
    /// Move particles by the midpoint rule through the grid velocity instead of forward Euler
    /// with their own velocity ([`sim::advection`]); a scene file sets it when it loads
    /// (`advection`). Default: `false`.
    pub midpoint_advection: bool,
    /// Use the fixed-iteration SOR solver instead of PCG. Default: `false` (PCG).
    pub use_sor: bool,
    /// Precondition PCG with MIC(0) instead of the multigrid V-cycle. Default: `false`.
    pub mic0: bool,
    /// SOR sweeps per step; more is more incompressible and slower. Default: `50`.
    pub sor_iterations: u32,
    /// SOR over-relaxation in (0, 2). Default: `1.9`.
    pub over_relaxation: f32,
    /// PCG relative tolerance; lower is more incompressible and slower. Default: `1e-2`.
    pub tolerance: f32,
    /// Particle separation passes per 1/60 s of simulated time, spread over the sub-steps; 0
    /// switches separation off. Default: `2`.
    pub separation_iterations: u32,
    /// Distance, in particle diameters from 0.5 to 1, below which separation pushes a pair
    /// apart; a scene file sets it when it loads (`separation_distance`). Default: `1.0`.
    pub separation_distance: f32,
    /// Drift (volume) compensation in the pressure solve. Default: `true`.
    pub drift_compensation: bool,
    /// Place the free surface inside its cell (ghost fluid) rather than at the air cell's
    /// centre; a scene file sets it when it loads (`surface`). Default: `false`.
    pub sub_cell_surface: bool,
    /// Let obstacles cut the grid's faces (fractional face weights, Batty et al. 2007) instead
    /// of being voxelised; a scene file sets it when it loads (`solid_faces`). Default: `false`.
    pub cut_solid_faces: bool,
    /// Run transfers and projection; off, particles only fall and collide. Default: `true`.
    pub fluid_solve: bool,
    /// Run separation and obstacle collisions; off, particles are only kept in the tank.
    /// Default: `true`.
    pub collisions: bool,
    /// Gravity strength, m/s². Default: `9.81`.
    pub gravity: f32,
    /// Largest cell distance per sub-step before a step is split. Default: `5.0`.
    pub max_cfl: f32,
    /// Most sub-steps per fixed step. Default: `10`.
    pub max_substeps: u32,
    /// Particle cap: spawns beyond it are refused with a message; clamped to
    /// [1000, [`MAX_PARTICLE_CAP`]]. Default: `250000`.
    pub max_particles: usize,
}

impl Default for FluidSettings {
    fn default() -> Self {
        let p = FluidParams::default();
        Self {
            flip_ratio: p.flip_ratio,
            apic: false,
            midpoint_advection: p.advection == Advection::Midpoint,
            use_sor: false,
            mic0: false,
            sor_iterations: p.sor_iterations,
            over_relaxation: p.over_relaxation,
            tolerance: p.tolerance,
            separation_iterations: p.separation_iterations,
            separation_distance: p.separation_distance,
            drift_compensation: p.drift_compensation,
            sub_cell_surface: p.sub_cell_surface,
            cut_solid_faces: p.cut_solid_faces,
            fluid_solve: true,
            collisions: true,
            gravity: sim::params::STANDARD_GRAVITY,
            max_cfl: p.max_cfl,
            max_substeps: p.max_substeps,
            max_particles: 250_000,
        }
    }
}

/// The highest particle cap the panel offers (the tank at resolution 300 holds about 240,000).
pub const MAX_PARTICLE_CAP: usize = 1_000_000;

/// Clamps `value` into `[lo, hi]` (NaN becomes `fallback`), noting any change.
fn clamp_f32(
    name: &str,
    value: f32,
    lo: f32,
    hi: f32,
    fallback: f32,
    notes: &mut Vec<String>,
) -> f32 {
    let out = if value.is_nan() {
        fallback
    } else {
        value.clamp(lo, hi)
    };
    if out != value {
        notes.push(format!("{name} {value} is out of range; using {out}"));
    }
    out
}

fn clamp_u32(name: &str, value: u32, lo: u32, hi: u32, notes: &mut Vec<String>) -> u32 {
    let out = value.clamp(lo, hi);
    if out != value {
        notes.push(format!("{name} {value} is out of range; using {out}"));
    }
    out
}

impl FluidSettings {
    /// The solver parameters, with every value clamped into its valid range; each clamp is
    /// described in the returned notes.
    pub fn to_params(&self) -> (FluidParams, Vec<String>) {
        let mut notes = Vec::new();
        let d = FluidParams::default();
        let params = FluidParams {
            gravity: Vec2::new(
                0.0,
                -clamp_f32("gravity", self.gravity, 0.0, 100.0, 9.81, &mut notes),
            ),
            flip_ratio: clamp_f32(
                "flip ratio",
                self.flip_ratio,
                0.0,
                1.0,
                d.flip_ratio,
                &mut notes,
            ),
            transfer: if self.apic {
                Transfer::Apic
            } else {
                Transfer::Flip
            },
            advection: if self.midpoint_advection {
                Advection::Midpoint
            } else {
                Advection::Euler
            },
            solver: if self.use_sor {
                PressureSolver::Sor
            } else {
                PressureSolver::Pcg
            },
            sor_iterations: clamp_u32("SOR iterations", self.sor_iterations, 0, 10_000, &mut notes),
            over_relaxation: clamp_f32(
                "over-relaxation",
                self.over_relaxation,
                0.1,
                1.99,
                d.over_relaxation,
                &mut notes,
            ),
            tolerance: clamp_f32(
                "tolerance",
                self.tolerance,
                1e-7,
                0.5,
                d.tolerance,
                &mut notes,
            ),
            max_iterations: d.max_iterations,
            preconditioner: if self.mic0 {
                Preconditioner::Mic0
            } else {
                Preconditioner::Multigrid
            },
            separation_iterations: clamp_u32(
                "separation iterations",
                self.separation_iterations,
                0,
                100,
                &mut notes,
            ),
            separation_distance: clamp_f32(
                "separation distance",
                self.separation_distance,
                sim::params::MIN_SEPARATION_DISTANCE,
                sim::params::MAX_SEPARATION_DISTANCE,
                d.separation_distance,
                &mut notes,
            ),
            drift_compensation: self.drift_compensation,
            sub_cell_surface: self.sub_cell_surface,
            cut_solid_faces: self.cut_solid_faces,
            drift_stiffness: d.drift_stiffness,
            max_cfl: clamp_f32("max CFL", self.max_cfl, 0.1, 100.0, d.max_cfl, &mut notes),
            max_substeps: clamp_u32("max sub-steps", self.max_substeps, 1, 100, &mut notes),
            fluid_solve: self.fluid_solve,
            collisions: self.collisions,
        };
        debug_assert_eq!(params.validate(), Ok(()));
        (params, notes)
    }

    /// The particle cap clamped into [1000, [`MAX_PARTICLE_CAP`]], noting any change.
    pub fn particle_cap(&self, notes: &mut Vec<String>) -> usize {
        let out = self.max_particles.clamp(1000, MAX_PARTICLE_CAP);
        if out != self.max_particles {
            notes.push(format!(
                "particle cap {} is out of range; using {out}",
                self.max_particles
            ));
        }
        out
    }
}

/// Where a scene comes from.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum SceneSource {
    /// A built-in scene (`assets/scenes/<name>.ron`, compiled in).
    Builtin(SceneKind),
    /// A scene file; its folder must have been registered at start-up
    /// ([`crate::scene_file::register_scene_dir`]).
    File(std::path::PathBuf),
}

impl Default for SceneSource {
    fn default() -> Self {
        SceneSource::Builtin(SceneKind::Tank)
    }
}

impl std::fmt::Display for SceneSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SceneSource::Builtin(kind) => write!(f, "{kind}"),
            SceneSource::File(path) => write!(f, "{}", path.display()),
        }
    }
}

/// Which scene is loaded; changing it (or [`SceneSettings::resolution`]) rebuilds the scene.
#[derive(Resource, Reflect, Clone, Debug, PartialEq, Default)]
#[reflect(Resource)]
pub struct SceneSettings {
    /// The scene. Default: the built-in `tank`.
    #[reflect(ignore)]
    pub scene: SceneSource,
    /// Cells across the tank height, clamped to [8, 800]; `None` for the scene file's own.
    /// Default: `None`.
    pub resolution: Option<u32>,
}

impl SceneSettings {
    /// A built-in scene at `resolution` (`None`: its own).
    pub fn builtin(kind: SceneKind, resolution: Option<u32>) -> Self {
        Self {
            scene: SceneSource::Builtin(kind),
            resolution,
        }
    }

    /// The built-in scene, if this is one.
    pub fn kind(&self) -> Option<SceneKind> {
        match self.scene {
            SceneSource::Builtin(kind) => Some(kind),
            SceneSource::File(_) => None,
        }
    }
}

/// Gravity sloshing: the gravity vector tilts left and right.
#[derive(Resource, Reflect, Clone, Debug, PartialEq)]
#[reflect(Resource)]
pub struct SloshSettings {
    /// Whether gravity tilts. Default: `false` (a scene file with `slosh` turns it on).
    pub enabled: bool,
    /// Square-wave tilt (the seed's abrupt flip) instead of a sinusoid. Default: `false`.
    pub switch: bool,
    /// Full period, s; clamped to [0.05, 1000]. Default: `2.0`.
    pub period: f32,
    /// Largest tilt, degrees; clamped to [0, 89]. Default: `10.0`.
    pub tilt_degrees: f32,
}

impl Default for SloshSettings {
    fn default() -> Self {
        let s = sim::Slosh::default();
        Self {
            enabled: false,
            switch: false,
            period: s.period,
            tilt_degrees: s.tilt_degrees,
        }
    }
}

impl SloshSettings {
    /// The core's tilt, clamped into range, or `None` when off.
    pub fn to_slosh(&self, notes: &mut Vec<String>) -> Option<sim::Slosh> {
        self.enabled.then(|| sim::Slosh {
            mode: if self.switch {
                SloshMode::Switch
            } else {
                SloshMode::Smooth
            },
            period: clamp_f32("slosh period", self.period, 0.05, 1000.0, 2.0, notes),
            tilt_degrees: clamp_f32("slosh tilt", self.tilt_degrees, 0.0, 89.0, 10.0, notes),
        })
    }
}

/// Pause and single-step.
#[derive(Resource, Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Resource)]
pub struct StepControl {
    /// Whether the simulation is paused. Default: `false`.
    pub paused: bool,
    /// Fixed steps still to run while paused (the `.` key adds one). Default: `0`.
    pub step_requests: u32,
}

/// Messages for the user (clamped settings, refused spawns), newest last.
#[derive(Resource, Clone, Debug, Default)]
pub struct FluidMessages {
    /// Recent messages, at most [`FluidMessages::KEEP`].
    pub recent: Vec<String>,
}

impl FluidMessages {
    /// How many messages are kept.
    pub const KEEP: usize = 8;

    /// Adds a message (and logs it), dropping repeats of the newest.
    pub fn push(&mut self, message: impl Into<String>) {
        let message = message.into();
        if self.recent.last() == Some(&message) {
            return;
        }
        info!("{message}");
        self.recent.push(message);
        if self.recent.len() > Self::KEEP {
            self.recent.remove(0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_and_out_of_range_settings_fall_back_with_a_note_each() {
        let bad = FluidSettings {
            flip_ratio: f32::NAN,
            tolerance: f32::INFINITY,
            over_relaxation: -3.0,
            gravity: f32::NAN,
            max_cfl: 0.0,
            sor_iterations: 0,
            max_substeps: 0,
            separation_iterations: 1000,
            separation_distance: 1.5,
            max_particles: 10,
            ..FluidSettings::default()
        };
        let (params, notes) = bad.to_params();
        assert_eq!(params.validate(), Ok(()));
        let d = FluidParams::default();
        assert_eq!(
            params.flip_ratio, d.flip_ratio,
            "NaN falls back to the default"
        );
        assert_eq!(params.gravity, d.gravity);
        assert_eq!(
            params.tolerance, 0.5,
            "infinity is clamped to the top of the range"
        );
        assert_eq!(params.over_relaxation, 0.1);
        assert_eq!(params.max_cfl, 0.1);
        assert_eq!(params.max_substeps, 1);
        assert_eq!(params.separation_iterations, 100);
        assert_eq!(params.separation_distance, 1.0);
        for name in [
            "flip ratio",
            "tolerance",
            "over-relaxation",
            "gravity",
            "max CFL",
            "max sub-steps",
            "separation iterations",
            "separation distance",
        ] {
            assert!(
                notes.iter().any(|n| n.starts_with(name)),
                "no note for {name}: {notes:?}"
            );
        }
        let mut notes = Vec::new();
        assert_eq!(bad.particle_cap(&mut notes), 1000);
        assert!(notes[0].contains("particle cap"));
        let huge = FluidSettings {
            max_particles: usize::MAX,
            ..FluidSettings::default()
        };
        assert_eq!(huge.particle_cap(&mut Vec::new()), MAX_PARTICLE_CAP);
    }

    #[test]
    fn sensible_settings_pass_through_without_notes() {
        let (params, notes) = FluidSettings::default().to_params();
        assert!(notes.is_empty(), "{notes:?}");
        assert_eq!(params, FluidParams::default());
    }
}
