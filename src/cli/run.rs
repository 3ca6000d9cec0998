//! `flipbox run`: a scene headless, through [`FluidPlugin`] (the sandbox's own systems).

use super::{SloshArg, SolverArg, TransferArg, parse_scene};
use crate::fluid::{FluidDiagnostics, FluidPlugin, FluidSettings, SceneSettings, SloshSettings};
use crate::sim::{CSV_HEADER, SceneConfig, SceneKind, Slosh, StepDiagnostics};
use bevy::app::FixedMain;
use bevy::prelude::*;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Flags of `flipbox run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// Scene: tank, dam_break, still or slosh.
    #[arg(long, value_parser = parse_scene, default_value = "tank")]
    pub scene: SceneKind,
    /// Cells across the tank height (default: the scene's own).
    #[arg(long)]
    pub res: Option<u32>,
    /// Simulated seconds to run (default 5).
    #[arg(long, conflicts_with = "steps")]
    pub seconds: Option<f64>,
    /// Steps to run.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Time step, s.
    #[arg(long, default_value_t = 1.0 / 60.0)]
    pub dt: f64,
    /// Pressure solver.
    #[arg(long, value_enum, default_value_t = SolverArg::Pcg)]
    pub solver: SolverArg,
    /// SOR iterations.
    #[arg(long, default_value_t = 50)]
    pub iterations: u32,
    /// PCG relative tolerance.
    #[arg(long, default_value_t = 1e-2)]
    pub tolerance: f32,
    /// PIC/FLIP blend (1 = pure FLIP).
    #[arg(long, default_value_t = 0.9)]
    pub flip_ratio: f32,
    /// Grid-to-particle transfer.
    #[arg(long, value_enum, default_value_t = TransferArg::Flip)]
    pub transfer: TransferArg,
    /// Gravity tilt shape (slosh scene).
    #[arg(long, value_enum, default_value_t = SloshArg::Smooth)]
    pub slosh_mode: SloshArg,
    /// Gravity tilt period, s.
    #[arg(long, default_value_t = 2.0)]
    pub slosh_period: f32,
    /// Gravity tilt angle, degrees.
    #[arg(long, default_value_t = 10.0)]
    pub slosh_tilt: f32,
    /// Write one CSV row per step here.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

/// What a run measured, for the summary.
#[derive(Clone, Debug, Default)]
pub struct RunSummary {
    /// Every step's diagnostics.
    pub history: Vec<StepDiagnostics>,
    /// Wall time of the whole run.
    pub wall: Duration,
}

impl RunArgs {
    /// The settings this run applies, or a message saying which flag is wrong.
    pub fn settings(&self) -> Result<(FluidSettings, SceneSettings, SloshSettings, u64), String> {
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 1.0) {
            return Err(format!("--dt {} must be in (0, 1] seconds", self.dt));
        }
        let slosh = Slosh {
            mode: self.slosh_mode.into(),
            period: self.slosh_period,
            tilt_degrees: self.slosh_tilt,
        };
        let config = SceneConfig {
            kind: self.scene,
            resolution: self.res,
            slosh,
        };
        let scene = config.build().map_err(|e| format!("--res/--slosh: {e}"))?;
        let fluid = FluidSettings {
            flip_ratio: self.flip_ratio,
            apic: self.transfer == TransferArg::Apic,
            use_sor: self.solver == SolverArg::Sor,
            sor_iterations: self.iterations,
            tolerance: self.tolerance,
            ..FluidSettings::default()
        };
        let (params, _) = fluid.to_params();
        let requested = crate::sim::FluidParams {
            flip_ratio: self.flip_ratio,
            tolerance: self.tolerance,
            sor_iterations: self.iterations,
            ..params
        };
        requested.validate().map_err(|e| e.to_string())?;
        let steps = match (self.steps, self.seconds) {
            (Some(n), _) => n,
            (None, Some(s)) if s.is_finite() && s >= 0.0 => (s / self.dt).round() as u64,
            (None, Some(s)) => return Err(format!("--seconds {s} must be a non-negative number")),
            (None, None) => (5.0 / self.dt).round() as u64,
        };
        if steps > 10_000_000 {
            return Err(format!("{steps} steps is more than 10 million"));
        }
        let sloshing = SloshSettings {
            enabled: self.scene == SceneKind::Slosh,
            switch: slosh.mode == crate::sim::SloshMode::Switch,
            period: slosh.period,
            tilt_degrees: slosh.tilt_degrees,
        };
        Ok((
            fluid,
            SceneSettings {
                scene: self.scene,
                resolution: scene.resolution,
            },
            sloshing,
            steps,
        ))
    }
}

/// A headless app running [`FluidPlugin`] with these settings at time step `dt`.
pub fn headless_app(
    fluid: FluidSettings,
    scene: SceneSettings,
    slosh: SloshSettings,
    dt: f64,
) -> App {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins.set(crate::fluid::task_pool_plugin()),
        FluidPlugin::default(),
    ))
    .insert_resource(Time::<Fixed>::from_seconds(dt))
    .insert_resource(fluid)
    .insert_resource(scene)
    .insert_resource(slosh);
    app.finish();
    app.cleanup();
    app
}

/// Runs the simulation, writing the CSV as it goes.
pub fn execute(args: &RunArgs) -> Result<RunSummary, String> {
    let (fluid, scene, slosh, steps) = args.settings()?;
    let mut csv = match &args.csv {
        Some(path) => {
            let file =
                File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
            let mut w = BufWriter::new(file);
            writeln!(w, "{CSV_HEADER}").map_err(|e| e.to_string())?;
            Some(w)
        }
        None => None,
    };
    let mut app = headless_app(fluid, scene, slosh, args.dt);
    let bar = ProgressBar::new(steps);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} steps {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let start = Instant::now();
    let mut history = Vec::with_capacity(steps as usize);
    for _ in 0..steps {
        app.world_mut().run_schedule(FixedMain);
        let d = app.world().resource::<FluidDiagnostics>().last;
        if let Some(w) = csv.as_mut() {
            writeln!(w, "{}", d.csv_row()).map_err(|e| e.to_string())?;
        }
        bar.inc(1);
        if d.step.is_multiple_of(30) {
            bar.set_message(format!("{:.2} ms/step", d.step_ms));
        }
        history.push(d);
    }
    bar.finish_and_clear();
    if let Some(mut w) = csv {
        w.flush().map_err(|e| e.to_string())?;
    }
    Ok(RunSummary {
        history,
        wall: start.elapsed(),
    })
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
        let leaks = self.history.iter().map(|d| d.leaks).max().unwrap_or(0);
        let nan = self.history.iter().any(|d| d.has_nan());
        format!(
            "{} steps, {:.2} s simulated in {:.2} s wall\n\
             particles {}  mean {:.3} ms/step  volume ratio {:.4}..{:.4}  mean div RMS {:.3e} 1/s\n\
             final: KE {:.3} J/m  RMS speed {:.3e} m/s  max speed {:.3} m/s  front {:.3} m  surface L/R {:.3}/{:.3} m\n\
             max leaks {}  NaN {}\n\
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
            if nan { "yes" } else { "no" },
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
