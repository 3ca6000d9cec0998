//! `flipbox run`: a scene headless, through [`FluidPlugin`] (the sandbox's own systems).

use super::{PreconditionerArg, SloshArg, SolverArg, TransferArg, parse_scene};
use crate::fluid::{
    FluidDiagnostics, FluidGrid, FluidInput, FluidPlugin, FluidSettings, ObstacleBody, Particle,
    Position, SceneFileState, SceneSettings, SceneSource, SloshSettings,
};
use crate::sim::scene::{MAX_RESOLUTION, MIN_RESOLUTION};
use crate::sim::sweep::SweepPath;
use crate::sim::{CSV_HEADER, SceneKind, SloshMode, StepDiagnostics};
use bevy::app::FixedMain;
use bevy::prelude::*;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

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

/// How the obstacle moves in a headless run.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObstaclePath {
    /// Where the scene puts it, at rest.
    Still,
    /// Back and forth along the tank at 30% of its height ([`SweepPath`]).
    Sweep,
}

/// What a run measured, for the summary.
#[derive(Clone, Debug, Default)]
pub struct RunSummary {
    /// Every step's diagnostics.
    pub history: Vec<StepDiagnostics>,
    /// Wall time of the whole run.
    pub wall: Duration,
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
fn partial_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run.csv".into());
    path.with_file_name(format!(".{name}.partial"))
}

/// A headless app running [`FluidPlugin`] with these settings at time step `dt`, its scene file
/// loaded (not yet built: that is the first step's first stage).
pub fn headless_app(
    fluid: FluidSettings,
    scene: SceneSettings,
    slosh: SloshSettings,
    dt: f64,
) -> Result<App, String> {
    headless_app_on(fluid, scene, slosh, dt, None)
}

/// [`headless_app`] with a compute pool of `threads` (one per core when `None`). The scene
/// file's own gravity and sloshing replace `fluid.gravity` and `slosh` when it loads.
pub fn headless_app_on(
    fluid: FluidSettings,
    scene: SceneSettings,
    slosh: SloshSettings,
    dt: f64,
    threads: Option<usize>,
) -> Result<App, String> {
    let mut app = App::new();
    if let SceneSource::File(path) = &scene.scene {
        crate::scene_file::register_scene_dir(&mut app, path)
            .map_err(|e| format!("--scene-file {e}"))?;
    }
    app.add_plugins((
        MinimalPlugins.set(crate::fluid::task_pool_plugin_with(threads)),
        FluidPlugin::default(),
    ))
    .insert_resource(Time::<Fixed>::from_seconds(dt))
    .insert_resource(fluid)
    .insert_resource(scene)
    .insert_resource(slosh);
    app.finish();
    app.cleanup();
    crate::fluid::wait_for_scene(&mut app, Duration::from_secs(30))?;
    Ok(app)
}

/// Drives the first obstacle along a [`SweepPath`] through [`FluidInput`], as the mouse does.
struct SweepDriver {
    path: SweepPath,
    obstacle: Entity,
}

impl SweepDriver {
    /// Finds the scene's first obstacle (the scene must already be loaded).
    fn new(app: &mut App, speed: f32) -> Option<Self> {
        let world = app.world_mut();
        let (obstacle, body) = world
            .query::<(Entity, &ObstacleBody)>()
            .iter(world)
            .min_by_key(|(e, _)| e.index())
            .map(|(e, b)| (e, b.0))?;
        let grid = &world.resource::<FluidGrid>().0.grid;
        let path = SweepPath::across(
            grid.interior_min(),
            grid.interior_size(),
            body.position,
            speed,
        );
        Some(Self { path, obstacle })
    }

    /// Sets the next step's drag target.
    fn steer(&mut self, app: &mut App, dt: f32) {
        let target = self.path.advance(dt);
        let mut input = app.world_mut().resource_mut::<FluidInput>();
        input.dragged = Some(self.obstacle);
        input.drag_target = Some(target);
    }
}

/// Runs the simulation, writing the CSV as it goes.
pub fn execute(args: &RunArgs) -> Result<RunSummary, RunError> {
    let plan = args.settings().map_err(RunError::Usage)?;
    let mut app = headless_app_on(
        plan.fluid.clone(),
        plan.scene.clone(),
        SloshSettings::default(),
        args.dt,
        args.threads,
    )
    .map_err(RunError::Usage)?;
    let spec = app
        .world()
        .resource::<SceneFileState>()
        .spec
        .clone()
        .ok_or_else(|| RunError::Usage(format!("scene {}: not loaded", plan.scene.scene)))?;
    let scene = spec
        .build(plan.scene.resolution)
        .map_err(|e| RunError::Usage(format!("{}: {e}", plan.scene.scene)))?;
    if plan.sweep_speed.is_some() && scene.obstacles.is_empty() {
        return Err(RunError::Usage(format!(
            "--obstacle-path sweep: scene {} has no obstacle to move",
            plan.scene.scene
        )));
    }
    plan.slosh
        .apply(&mut app.world_mut().resource_mut::<SloshSettings>());
    if let Some(surface) = args.surface {
        app.world_mut()
            .resource_mut::<FluidSettings>()
            .sub_cell_surface = surface == SurfaceArg::SubCell;
    }
    if let Some(transfer) = args.transfer {
        app.world_mut().resource_mut::<FluidSettings>().apic = transfer == TransferArg::Apic;
    }
    if let Some(advection) = args.advection {
        app.world_mut()
            .resource_mut::<FluidSettings>()
            .midpoint_advection = advection == AdvectionArg::Midpoint;
    }
    if let Some(d) = args.separation_distance {
        app.world_mut()
            .resource_mut::<FluidSettings>()
            .separation_distance = d;
    }
    let mut csv = match &args.csv {
        Some(path) => {
            let partial = partial_path(path);
            let file = File::create(&partial).map_err(|e| {
                RunError::Usage(format!("--csv {}: cannot write: {e}", path.display()))
            })?;
            let mut w = BufWriter::new(file);
            writeln!(w, "{CSV_HEADER}").map_err(|e| RunError::Usage(e.to_string()))?;
            Some((w, partial, path.clone()))
        }
        None => None,
    };
    let mut sweep = None;
    let bar = ProgressBar::new(plan.steps);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} steps {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let start = Instant::now();
    let mut history = Vec::with_capacity(plan.steps.min(1 << 20) as usize);
    let mut io_error = None;
    for step in 0..plan.steps {
        if step == 1
            && let Some(speed) = plan.sweep_speed
        {
            // The scene loads in the first step; the sweep starts from where it put the obstacle.
            sweep = SweepDriver::new(&mut app, speed);
        }
        if let Some(s) = sweep.as_mut() {
            s.steer(&mut app, args.dt as f32);
        }
        if args.inject_nan_at == Some(step) {
            let world = app.world_mut();
            let mut q = world.query_filtered::<&mut Position, With<Particle>>();
            if let Some(mut p) = q.iter_mut(world).next() {
                p.0.x = f32::NAN;
            }
        }
        app.world_mut().run_schedule(FixedMain);
        let d = app.world().resource::<FluidDiagnostics>().last;
        if let Some((w, ..)) = csv.as_mut()
            && io_error.is_none()
            && let Err(e) = writeln!(w, "{}", d.csv_row())
        {
            io_error = Some(e);
        }
        bar.inc(1);
        if d.step.is_multiple_of(30) {
            bar.set_message(format!("{:.2} ms/step", d.step_ms));
        }
        history.push(d);
    }
    bar.finish_and_clear();
    if let Some((mut w, partial, path)) = csv {
        let flushed = match io_error {
            Some(e) => Err(e),
            None => w.flush(),
        };
        drop(w);
        let done = flushed.and_then(|_| std::fs::rename(&partial, &path));
        if let Err(e) = done {
            let _ = std::fs::remove_file(&partial);
            return Err(RunError::Usage(format!(
                "--csv {}: writing failed ({e}); any earlier file is untouched",
                path.display()
            )));
        }
    }
    let summary = RunSummary {
        history,
        wall: start.elapsed(),
    };
    let bad: usize = summary.history.iter().map(|d| d.non_finite).sum();
    if bad > 0 {
        let first = summary.history.iter().find(|d| d.non_finite > 0);
        return Err(RunError::NonFinite(format!(
            "{bad} particle(s) went NaN or infinite (first at step {}) and were removed\n{}",
            first.map_or(0, |d| d.step),
            summary.report()
        )));
    }
    Ok(summary)
}

impl RunSummary {
    /// A few lines for the terminal.
    pub fn report(&self) -> String {
        let Some(last) = self.history.last() else {
            return "no steps run".to_string();
        };
        let n = self.history.len() as f32;
        let mean_ms = self.history.iter().map(|d| d.step_ms).sum::<f32>() / n;
        let (vlo, vhi) = self.history.iter().fold((f32::MAX, f32::MIN), |(a, b), d| {
            (a.min(d.volume_ratio), b.max(d.volume_ratio))
        });
        let div = self.history.iter().map(|d| d.div_rms).sum::<f32>() / n;
        let leaks: usize = self.history.iter().map(|d| d.leaks).sum();
        let tunnelled: usize = self.history.iter().map(|d| d.tunnelled).sum();
        let non_finite: usize = self.history.iter().map(|d| d.non_finite).sum();
        format!(
            "{} steps, {:.2} s simulated in {:.2} s wall\n\
             particles {}  mean {:.3} ms/step  volume ratio {:.4}..{:.4}  mean div RMS {:.3e} 1/s\n\
             final: KE {:.3} J/m  RMS speed {:.3e} m/s  max speed {:.3} m/s  front {:.3} m  surface L/R {:.3}/{:.3} m\n\
             leaks {} (tunnelled {})  non-finite {}\n\
             mean ms per stage: {}",
            self.history.len(),
            last.t,
            self.wall.as_secs_f32(),
            last.particles,
            mean_ms,
            vlo,
            vhi,
            div,
            last.kinetic_energy,
            last.rms_speed,
            last.max_speed,
            last.front_x,
            last.surface_left,
            last.surface_right,
            leaks,
            tunnelled,
            non_finite,
            stage_means(&self.history)
        )
    }
}

/// "name 1.23, …" of the mean time per stage.
fn stage_means(history: &[StepDiagnostics]) -> String {
    let n = history.len().max(1) as f32;
    let mut sums = [0.0f32; 9];
    for d in history {
        for (s, (_, v)) in sums.iter_mut().zip(d.stages.entries()) {
            *s += v / n;
        }
    }
    crate::sim::StageTimes::default()
        .entries()
        .iter()
        .zip(sums)
        .map(|((name, _), v)| format!("{name} {v:.2}"))
        .collect::<Vec<_>>()
        .join(", ")
}
