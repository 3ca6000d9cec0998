//! The flags of `flipbox run` and their checks: every bad value is refused with a message that
//! names its flag (exit status 2) before anything runs, and the accepted ones become a
//! [`RunPlan`].

use crate::cli::{PreconditionerArg, SloshArg, SolverArg, TransferArg, parse_scene};
use crate::fluid::{FluidSettings, SceneSettings, SceneSource, SloshSettings};
use crate::sim::scene::{MAX_RESOLUTION, MIN_RESOLUTION};
use crate::sim::{SceneKind, SloshMode};
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};

/// Flags of `flipbox run`.
#[derive(Args, Debug, Clone)]
#[command(allow_negative_numbers = true)]
pub struct RunArgs {
    /// Built-in scene: tank, dam_break, still, slosh or float.
    #[arg(long, value_parser = parse_scene, default_value = "tank", conflicts_with = "scene_file")]
    pub scene: SceneKind,
    /// A scene file (RON, as `assets/scenes/*.ron`) instead of a built-in scene.
    #[arg(long, value_name = "PATH")]
    pub scene_file: Option<PathBuf>,
    /// Cells across the tank height, 8 to 800 (default: the scene's own).
    #[arg(long)]
    pub res: Option<u32>,
    /// Simulated seconds to run, more than 0 (default 5).
    #[arg(long, conflicts_with = "steps", allow_hyphen_values = true)]
    pub seconds: Option<f64>,
    /// Steps to run, at least 1.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Time step, s, in (0, 1].
    #[arg(long, default_value_t = 1.0 / 60.0, allow_hyphen_values = true)]
    pub dt: f64,
    /// Pressure solver.
    #[arg(long, value_enum, default_value_t = SolverArg::Pcg)]
    pub solver: SolverArg,
    /// SOR sweeps per step, 1 to 10000.
    #[arg(long, default_value_t = 50)]
    pub iterations: u32,
    /// PCG preconditioner.
    #[arg(long, value_enum, default_value_t = PreconditionerArg::Multigrid)]
    pub preconditioner: PreconditionerArg,
    /// PCG relative tolerance, in [1e-7, 0.5].
    #[arg(long, default_value_t = 1e-2, allow_hyphen_values = true)]
    pub tolerance: f32,
    /// PIC/FLIP blend in [0, 1] (1 = pure FLIP).
    #[arg(long, default_value_t = 0.9, allow_hyphen_values = true)]
    pub flip_ratio: f32,
    /// Largest distance, in cells, anything may travel in one sub-step, in [0.1, 100]; the
    /// step is split when it would be exceeded.
    #[arg(long, allow_hyphen_values = true)]
    pub max_cfl: Option<f32>,
    /// Particle separation passes per 1/60 s of simulated time, 0 to 100 (0 switches separation
    /// off).
    #[arg(long)]
    pub separation: Option<u32>,
    /// Distance, in particle diameters from 0.5 to 1, below which separation pushes a pair
    /// apart (default: the scene file's `separation_distance`, else 1).
    #[arg(long, allow_hyphen_values = true)]
    pub separation_distance: Option<f32>,
    /// Grid-to-particle transfer (default: the scene file's `transfer`, else flip).
    #[arg(long, value_enum)]
    pub transfer: Option<TransferArg>,
    /// How particles move over a sub-step (default: the scene file's `advection`, else euler).
    #[arg(long, value_enum)]
    pub advection: Option<AdvectionArg>,
    /// Where the pressure solve puts the free surface: inside its cell (ghost fluid) or at the
    /// air cell's centre (default: the scene file's `surface`).
    #[arg(long, value_enum)]
    pub surface: Option<SurfaceArg>,
    /// How obstacles meet the pressure solve: cutting the faces they cross (fractional face
    /// weights) or voxelised (default: the scene file's `solid_faces`, else voxel).
    #[arg(long, value_enum)]
    pub solid_faces: Option<SolidFacesArg>,
    /// Gravity tilt shape (default: the scene file's, else smooth). Any slosh flag turns the
    /// tilt on.
    #[arg(long, value_enum)]
    pub slosh_mode: Option<SloshArg>,
    /// Gravity tilt period, s, in [0.05, 1000] (default: the scene file's, else 2).
    #[arg(long, allow_hyphen_values = true)]
    pub slosh_period: Option<f32>,
    /// Gravity tilt angle, degrees, in [0, 89] (default: the scene file's, else 10).
    #[arg(long, allow_hyphen_values = true)]
    pub slosh_tilt: Option<f32>,
    /// Move the scene's first obstacle along a scripted path, through the same input the mouse
    /// drag uses.
    #[arg(long, value_enum, default_value_t = ObstaclePath::Still)]
    pub obstacle_path: ObstaclePath,
    /// Speed of the scripted obstacle, m/s, in (0, 100] (needs --obstacle-path sweep).
    #[arg(long, allow_hyphen_values = true)]
    pub obstacle_speed: Option<f32>,
    /// Write one CSV row per step here. An existing file is never replaced unless --force.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Replace an existing --csv file (only once the run has written the new one).
    #[arg(long)]
    pub force: bool,
    /// Threads of the compute pool, 1 to 1024 (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Fault injection for tests: write NaN into one particle's position before this step.
    #[arg(long, hide = true, value_name = "STEP")]
    pub inject_nan_at: Option<u64>,
}

/// `--advection`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdvectionArg {
    /// The midpoint rule through the grid velocity (second order).
    Midpoint,
    /// Forward Euler with each particle's own velocity (Müller's #18).
    Euler,
}

/// `--surface`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurfaceArg {
    /// Where the density falls to half the rest density (ghost fluid).
    SubCell,
    /// At the centre of the first air cell.
    Cell,
}

/// `--solid-faces`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolidFacesArg {
    /// Each face weighted by the share of it outside the obstacle (Batty et al. 2007).
    Cut,
    /// A cell is solid when its centre is inside the obstacle.
    Voxel,
}

/// How the obstacle moves in a headless run.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObstaclePath {
    /// Where the scene puts it, at rest.
    Still,
    /// Back and forth along the tank at 30% of its height ([`SweepPath`](crate::sim::sweep::SweepPath)).
    Sweep,
}

/// Why a run did not go as asked: bad input (exit status 2) or a run that produced
/// non-finite particles (exit status 3).
#[derive(Clone, Debug, PartialEq)]
pub enum RunError {
    /// A flag or file is wrong; nothing was run or written.
    Usage(String),
    /// The run finished, but some step produced NaN or infinite particles.
    NonFinite(String),
}

impl RunError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::Usage(_) => 2,
            RunError::NonFinite(_) => 3,
        }
    }
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Usage(m) | RunError::NonFinite(m) => f.write_str(m),
        }
    }
}

/// `--flag value must …`: the message for a bad flag value.
fn bad(flag: &str, value: impl std::fmt::Display, expected: &str) -> String {
    format!("--{flag} {value}: must be {expected}")
}

fn check_f32(flag: &str, value: f32, lo: f32, hi: f32) -> Result<(), String> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(bad(flag, value, &format!("a number in [{lo}, {hi}]")))
    }
}

/// Slosh flags given on the command line, applied over the scene file's.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SloshOverride {
    /// `--slosh-mode`.
    pub mode: Option<SloshMode>,
    /// `--slosh-period`.
    pub period: Option<f32>,
    /// `--slosh-tilt`.
    pub tilt: Option<f32>,
}

impl SloshOverride {
    /// `slosh` with the given flags applied (any flag turns the tilt on).
    pub fn apply(&self, slosh: &mut SloshSettings) {
        if *self == Self::default() {
            return;
        }
        slosh.enabled = true;
        if let Some(m) = self.mode {
            slosh.switch = m == SloshMode::Switch;
        }
        if let Some(p) = self.period {
            slosh.period = p;
        }
        if let Some(t) = self.tilt {
            slosh.tilt_degrees = t;
        }
    }
}

/// The checked settings of one run.
#[derive(Clone, Debug)]
pub struct RunPlan {
    /// Solver settings.
    pub fluid: FluidSettings,
    /// Scene and resolution.
    pub scene: SceneSettings,
    /// Slosh flags over the scene's own.
    pub slosh: SloshOverride,
    /// Steps to run.
    pub steps: u64,
    /// The obstacle's scripted speed, if it sweeps.
    pub sweep_speed: Option<f32>,
}

impl RunArgs {
    /// The settings this run applies, or a message naming the flag that is wrong.
    pub fn settings(&self) -> Result<RunPlan, String> {
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 1.0) {
            return Err(bad("dt", self.dt, "a number of seconds in (0, 1]"));
        }
        if let Some(res) = self.res
            && !(MIN_RESOLUTION..=MAX_RESOLUTION).contains(&res)
        {
            return Err(bad(
                "res",
                res,
                &format!("a whole number of cells in [{MIN_RESOLUTION}, {MAX_RESOLUTION}]"),
            ));
        }
        if let Some(n) = self.threads
            && !(1..=1024).contains(&n)
        {
            return Err(bad("threads", n, "a whole number in [1, 1024]"));
        }
        if !(1..=10_000).contains(&self.iterations) {
            return Err(bad(
                "iterations",
                self.iterations,
                "a whole number of SOR sweeps in [1, 10000]",
            ));
        }
        check_f32("tolerance", self.tolerance, 1e-7, 0.5)?;
        check_f32("flip-ratio", self.flip_ratio, 0.0, 1.0)?;
        if let Some(c) = self.max_cfl {
            check_f32("max-cfl", c, 0.1, 100.0)?;
        }
        if let Some(n) = self.separation
            && n > 100
        {
            return Err(bad("separation", n, "a whole number of passes in [0, 100]"));
        }
        if let Some(d) = self.separation_distance {
            check_f32(
                "separation-distance",
                d,
                crate::sim::params::MIN_SEPARATION_DISTANCE,
                crate::sim::params::MAX_SEPARATION_DISTANCE,
            )?;
        }
        if let Some(p) = self.slosh_period {
            check_f32("slosh-period", p, 0.05, 1000.0)?;
        }
        if let Some(t) = self.slosh_tilt {
            check_f32("slosh-tilt", t, 0.0, 89.0)?;
        }
        let sweep_speed = match (self.obstacle_path, self.obstacle_speed) {
            (ObstaclePath::Sweep, speed) => {
                let v = speed.unwrap_or(4.0);
                if !(v.is_finite() && v > 0.0 && v <= 100.0) {
                    return Err(bad("obstacle-speed", v, "a speed in (0, 100] m/s"));
                }
                Some(v)
            }
            (ObstaclePath::Still, Some(v)) => {
                return Err(format!(
                    "--obstacle-speed {v} needs --obstacle-path sweep (the obstacle is still)"
                ));
            }
            (ObstaclePath::Still, None) => None,
        };
        let source = match &self.scene_file {
            Some(path) => {
                if !path.is_file() {
                    return Err(format!("--scene-file {}: no such file", path.display()));
                }
                SceneSource::File(path.clone())
            }
            None => SceneSource::Builtin(self.scene),
        };
        let defaults = FluidSettings::default();
        let fluid = FluidSettings {
            flip_ratio: self.flip_ratio,
            apic: self.transfer == Some(TransferArg::Apic),
            use_sor: self.solver == SolverArg::Sor,
            mic0: self.preconditioner == PreconditionerArg::Mic0,
            sor_iterations: self.iterations,
            tolerance: self.tolerance,
            max_cfl: self.max_cfl.unwrap_or(defaults.max_cfl),
            separation_iterations: self.separation.unwrap_or(defaults.separation_iterations),
            ..defaults
        };
        let steps = match (self.steps, self.seconds) {
            (Some(0), _) => return Err(bad("steps", 0, "at least 1")),
            (Some(n), _) => n,
            (None, Some(s)) => {
                if !(s.is_finite() && s > 0.0) {
                    return Err(bad("seconds", s, "a positive number of seconds"));
                }
                ((s / self.dt).round() as u64).max(1)
            }
            (None, None) => (5.0 / self.dt).round() as u64,
        };
        if steps > 10_000_000 {
            return Err(format!(
                "--steps/--seconds: {steps} steps is more than 10 million"
            ));
        }
        if let Some(path) = &self.csv {
            check_csv_path(path, self.force)?;
        }
        Ok(RunPlan {
            fluid,
            scene: SceneSettings {
                scene: source,
                resolution: self.res,
            },
            slosh: SloshOverride {
                mode: self.slosh_mode.map(Into::into),
                period: self.slosh_period,
                tilt: self.slosh_tilt,
            },
            steps,
            sweep_speed,
        })
    }
}

/// Refuses a `--csv` path that cannot be written, or that would replace a file without
/// `--force`.
fn check_csv_path(path: &Path, force: bool) -> Result<(), String> {
    if path.is_dir() {
        return Err(format!("--csv {}: is a folder", path.display()));
    }
    if path.exists() && !force {
        return Err(format!(
            "--csv {}: the file exists; pass --force to replace it",
            path.display()
        ));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(format!(
            "--csv {}: folder {} does not exist",
            path.display(),
            parent.display()
        ));
    }
    Ok(())
}

/// The file a CSV is written to before it replaces `path`: a hidden sibling, so a run that
/// fails half-way never leaves a truncated file under the user's name.
pub(super) fn partial_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run.csv".into());
    path.with_file_name(format!(".{name}.partial"))
}
