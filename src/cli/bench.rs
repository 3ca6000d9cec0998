//! `flipbox bench`: speed charted against accuracy, particles against step rate, and where the
//! time goes, all measured through [`FluidPlugin`](crate::fluid::FluidPlugin) (the sandbox's own
//! systems). Writes CSVs, SVG and PNG charts, and the stability matrix into a folder; the
//! speed/accuracy chart's points and their measuring are in `points.rs`.

use super::charts::{RateSeries, SpeedAccuracy, Stages, StepRates, both};
use super::points::{
    Sizes, TIMING_ROUNDS, configs, mean, mean_stages, measure, median, median_of_rounds, run_scene,
    speed_accuracy_csv, timed_tank,
};
use crate::fluid::FluidSettings;
use crate::sim::stability::{self, StabilityCase};
use crate::sim::{SceneKind, StageTimes};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Flags of `flipbox bench`.
#[derive(Args, Debug, Clone)]
pub struct BenchArgs {
    /// Folder for the CSVs and charts (created if missing).
    #[arg(long, default_value = "bench")]
    pub out: PathBuf,
    /// A small subset that finishes in under two minutes.
    #[arg(long)]
    pub quick: bool,
}

/// Runs the benchmark and writes its files; returns a summary for the terminal.
pub fn execute(args: &BenchArgs) -> Result<String, String> {
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;
    plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        epaint_default_fonts::UBUNTU_LIGHT,
    )
    .map_err(|_| "cannot load the chart font".to_string())?;
    let sizes = if args.quick {
        Sizes {
            warmup: 20,
            timed: 60,
            slosh_seconds: 10.0,
            still_seconds: 2.0,
        }
    } else {
        Sizes {
            warmup: 30,
            timed: 180,
            slosh_seconds: 30.0,
            still_seconds: 10.0,
        }
    };
    let configs = configs(args.quick);
    let rate_res: &[u32] = if args.quick {
        &[50, 100]
    } else {
        &[50, 100, 200]
    };
    let fills: &[f32] = if args.quick {
        &[0.3, 1.0]
    } else {
        &[0.2, 0.4, 0.7, 1.0]
    };
    let stage_res: &[u32] = if args.quick {
        &[50, 100]
    } else {
        &[50, 100, 200]
    };
    let stability_cases: &[StabilityCase] = if args.quick {
        &[StabilityCase::Defaults, StabilityCase::Sor5]
    } else {
        &StabilityCase::ALL
    };
    let timing_rounds = if args.quick { 0 } else { TIMING_ROUNDS };
    let total = 1
        + configs.len() * (1 + timing_rounds)
        + rate_res.len() * fills.len()
        + 4 * fills.len()
        + stage_res.len()
        + stability_cases.len()
        + 3;
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );

    // Reference dam-break front: the finest, most accurate run.
    bar.set_message("reference dam break");
    let fine = FluidSettings {
        tolerance: 1e-5,
        ..FluidSettings::default()
    };
    let reference_front = run_scene(&fine, SceneKind::DamBreak, 128, 30, None)
        .last()
        .map(|d| d.front_x)
        .unwrap_or(0.0);
    bar.inc(1);

    let mut measured = Vec::new();
    for c in &configs {
        bar.set_message(c.label.clone());
        measured.push(measure(c, &sizes, reference_front));
        bar.inc(1);
    }
    let rounds: Vec<Vec<f32>> = (0..timing_rounds)
        .map(|round| {
            configs
                .iter()
                .map(|c| {
                    bar.set_message(format!("{}, timing round {}", c.label, round + 2));
                    let ms = median(&timed_tank(c, &sizes), |d| d.step_ms);
                    bar.inc(1);
                    ms
                })
                .collect()
        })
        .collect();
    median_of_rounds(&mut measured, &rounds);
    let csv = speed_accuracy_csv(&configs, &measured);
    std::fs::write(args.out.join("speed_accuracy.csv"), &csv).map_err(|e| e.to_string())?;
    both(
        &args.out,
        "speed_accuracy",
        (1400, 1000),
        &SpeedAccuracy(&configs, &measured),
    )?;

    // Particles against step rate.
    let mut rates_csv = String::from("series,particles,ms_per_step,steps_per_s\n");
    let mut rate =
        |label: String, settings: &FluidSettings, res: u32, bar: &ProgressBar| -> Vec<(f32, f32)> {
            fills
                .iter()
                .map(|&f| {
                    bar.set_message(format!("{label} fill {f}"));
                    let h = run_scene(
                        settings,
                        SceneKind::Tank,
                        res,
                        sizes.warmup + sizes.timed / 2,
                        Some(f),
                    );
                    let timed = &h[sizes.warmup as usize..];
                    let ms = median(timed, |d| d.step_ms);
                    let n = timed.last().map(|d| d.particles).unwrap_or(0);
                    let _ = writeln!(
                        rates_csv,
                        "{label},{n},{ms:.4},{:.1}",
                        1000.0 / ms.max(1e-6)
                    );
                    bar.inc(1);
                    (n as f32, 1000.0 / ms.max(1e-6))
                })
                .collect()
        };
    let d = FluidSettings::default();
    let grids: RateSeries = rate_res
        .iter()
        .map(|&r| (format!("res {r}"), rate(format!("res {r}"), &d, r, &bar)))
        .collect();
    let modes: RateSeries = [
        ("all", FluidSettings::default()),
        (
            "collisions only",
            FluidSettings {
                fluid_solve: false,
                ..d.clone()
            },
        ),
        (
            "fluid only",
            FluidSettings {
                collisions: false,
                ..d.clone()
            },
        ),
        (
            "none",
            FluidSettings {
                fluid_solve: false,
                collisions: false,
                ..d.clone()
            },
        ),
    ]
    .into_iter()
    .map(|(l, s)| (l.to_string(), rate(l.to_string(), &s, 100, &bar)))
    .collect();
    std::fs::write(args.out.join("particles_step_rate.csv"), &rates_csv)
        .map_err(|e| e.to_string())?;
    both(
        &args.out,
        "particles_step_rate",
        (1400, 600),
        &StepRates(&grids, &modes),
    )?;

    // Stage breakdown.
    let mut stages = Vec::new();
    let mut stages_csv = String::from("resolution,particles");
    for (name, _) in StageTimes::default().entries() {
        let _ = write!(stages_csv, ",{name}");
    }
    stages_csv.push_str(",total\n");
    for &r in stage_res {
        bar.set_message(format!("stages at res {r}"));
        let h = run_scene(&d, SceneKind::Tank, r, sizes.warmup + sizes.timed, None);
        let timed = &h[sizes.warmup as usize..];
        let s = mean_stages(timed);
        let n = timed.last().map(|d| d.particles).unwrap_or(0);
        let _ = write!(stages_csv, "{r},{n}");
        for (_, v) in s.entries() {
            let _ = write!(stages_csv, ",{v:.4}");
        }
        let _ = writeln!(stages_csv, ",{:.4}", mean(timed, |d| d.step_ms));
        stages.push((r, n, s));
        bar.inc(1);
    }
    std::fs::write(args.out.join("stage_breakdown.csv"), &stages_csv).map_err(|e| e.to_string())?;
    both(&args.out, "stage_breakdown", (1000, 700), &Stages(&stages))?;

    // Stability matrix.
    let mut rows = Vec::new();
    for &case in stability_cases {
        bar.set_message(case.label());
        let tank = crate::scene_file::builtin_spec(SceneKind::Tank)
            .map_err(|e| format!("tank.ron: {e}"))?
            .build(Some(50))
            .map_err(|e| format!("tank.ron: {e}"))?;
        rows.push(stability::run_case(
            case,
            tank,
            if args.quick { 3.0 } else { 10.0 },
        ));
        bar.inc(1);
    }
    let matrix = stability::table(&rows);
    std::fs::write(args.out.join("stability.md"), &matrix).map_err(|e| e.to_string())?;

    // Accuracy against resolution, with the free surface in its cell and at the air centre.
    let accuracy_res: &[u32] = if args.quick {
        &[25, 50]
    } else {
        &[25, 50, 100, 150, 200]
    };
    let rows = super::accuracy::measure(accuracy_res, |m| bar.set_message(m.to_string()))?;
    std::fs::write(
        args.out.join("accuracy_resolution.csv"),
        super::accuracy::csv(&rows),
    )
    .map_err(|e| e.to_string())?;
    both(
        &args.out,
        "accuracy_resolution",
        (1400, 1000),
        &super::accuracy::AccuracyChart(&rows),
    )?;
    bar.inc(1);

    // Which stage takes the waves' energy (res 50, where the damping shows plainly).
    let variants = super::ablation::variants();
    let variants = if args.quick {
        &variants[..2]
    } else {
        &variants[..]
    };
    let volume_seconds = if args.quick { 10.0 } else { 60.0 };
    let rows = super::ablation::measure(
        variants,
        50,
        super::ablation::KICK_RUNS,
        volume_seconds,
        |m| bar.set_message(m.to_string()),
    )?;
    std::fs::write(args.out.join("ablation.csv"), super::ablation::csv(&rows))
        .map_err(|e| e.to_string())?;
    both(
        &args.out,
        "ablation",
        (1400, 620),
        &super::ablation::AblationChart(&rows),
    )?;
    bar.inc(1);

    // The README's accuracy figures, at their fixed settings.
    bar.set_message("published figures");
    let figures = super::figures::csv(&super::figures::measure(""));
    std::fs::write(args.out.join("figures.csv"), &figures).map_err(|e| e.to_string())?;
    bar.inc(1);
    bar.finish_and_clear();

    let mut summary = String::new();
    let _ = writeln!(summary, "wrote {} (CSV, SVG, PNG)", args.out.display());
    let _ = writeln!(summary, "\nspeed vs accuracy (tank):\n{csv}");
    let _ = writeln!(summary, "particles vs step rate:\n{rates_csv}");
    let _ = writeln!(summary, "stage breakdown (ms):\n{stages_csv}");
    let _ = writeln!(
        summary,
        "stability matrix (tank res 50, dragged obstacle):\n{matrix}"
    );
    let _ = writeln!(summary, "published figures:\n{figures}");
    Ok(summary)
}
