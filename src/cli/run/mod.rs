//! `flipbox run`: a scene headless, through [`FluidPlugin`] (the sandbox's own systems); its
//! flags and their checks are in `args.rs`.

mod args;

use args::partial_path;

pub use args::{
    AdvectionArg, ObstaclePath, RunArgs, RunError, RunPlan, SloshOverride, SolidFacesArg,
    SurfaceArg,
};

use super::TransferArg;
use crate::fluid::{
    FluidDiagnostics, FluidGrid, FluidInput, FluidPlugin, FluidSettings, ObstacleBody, Particle,
    Position, SceneFileState, SceneSettings, SceneSource, SloshSettings,
};
use crate::sim::sweep::SweepPath;
use crate::sim::{CSV_HEADER, SceneKind, StepDiagnostics};
use bevy::app::FixedMain;
use bevy::prelude::*;
use indicatif::{ProgressBar, ProgressStyle};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::time::{Duration, Instant};

/// What a run measured, for the summary.
#[derive(Clone, Debug, Default)]
pub struct RunSummary {
    /// Every step's diagnostics.
    pub history: Vec<StepDiagnostics>,
    /// Wall time of the whole run.
    pub wall: Duration,
    /// The run's cap on sub-steps a step ([`FluidSettings::max_substeps`]): a step at the cap
    /// may carry water past a wall by more than `max_cfl` cells, which counts as a leak, and
    /// the report says so.
    pub max_substeps: u32,
    /// The run's [`FluidSettings::max_cfl`], cells.
    pub max_cfl: f32,
}

/// A headless app of the built-in `scene` at `resolution` with `fluid`, stepping 1/60 s, its
/// sloshing on for the slosh scene: how the bench's measures run a scene.
pub fn builtin_app(fluid: FluidSettings, scene: SceneKind, resolution: u32) -> App {
    let slosh = SloshSettings {
        enabled: scene == SceneKind::Slosh,
        ..default()
    };
    headless_app(
        fluid,
        SceneSettings::builtin(scene, Some(resolution)),
        slosh,
        1.0 / 60.0,
    )
    .expect("the built-in scenes load (tested)")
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
    if let Some(faces) = args.solid_faces {
        app.world_mut()
            .resource_mut::<FluidSettings>()
            .cut_solid_faces = faces == SolidFacesArg::Cut;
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
    let settings = app.world().resource::<FluidSettings>();
    let summary = RunSummary {
        history,
        wall: start.elapsed(),
        max_substeps: settings.max_substeps,
        max_cfl: settings.max_cfl,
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
             leaks {} (tunnelled {})  non-finite {}{}\n\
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
            self.cap_note(leaks),
            stage_means(&self.history)
        )
    }

    /// Why leaks were counted, where the sub-step cap may explain them: the steps that ran at
    /// the cap, in which the CFL rule no longer bounds how far water moves.
    fn cap_note(&self, leaks: usize) -> String {
        let (cap, max_cfl) = (self.max_substeps, self.max_cfl);
        let capped = self.history.iter().filter(|d| d.substeps >= cap).count();
        if leaks == 0 || capped == 0 || cap == 0 {
            return String::new();
        }
        format!(
            "\nnote: {capped} of {} steps ran at the cap of {cap} sub-steps, where water may be \
             carried past a wall by more than max_cfl ({max_cfl}) cells, which counts as a leak; \
             a larger --max-cfl or a shorter --dt lets the plan keep to it",
            self.history.len()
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
