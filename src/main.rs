//! `flipbox`: the sandbox window, or a headless subcommand.

use bevy::app::AppExit;
use clap::Parser;
use flipbox::cli::{Cli, Command, bench, run, scaling};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Run(args)) => match run::execute(&args) {
            Ok(summary) => {
                println!("{}", summary.report());
                ExitCode::SUCCESS
            }
            Err(error) => {
                eprintln!("error: {error}");
                ExitCode::from(error.exit_code())
            }
        },
        Some(Command::Bench(args)) => match bench::execute(&args) {
            Ok(summary) => {
                println!("{summary}");
                ExitCode::SUCCESS
            }
            Err(message) => {
                eprintln!("error: {message}");
                ExitCode::from(2)
            }
        },
        Some(Command::Scaling(args)) => match scaling::execute(&args) {
            Ok(table) => {
                println!("{table}");
                ExitCode::SUCCESS
            }
            Err(message) => {
                eprintln!("error: {message}");
                ExitCode::from(2)
            }
        },
        Some(Command::RenderBench(a)) => {
            let r = flipbox::sandbox::render_bench(flipbox::sandbox::RenderBenchPlan {
                scene: a.scene,
                resolution: a.res,
                frames: a.frames,
                physics: !a.paused,
                pacing: !a.no_pacing,
                look: a.look.into(),
            });
            println!(
                "{} particles, {:?} look, {} frames in {:.2} s: {:.1} FPS; {} fixed steps ({:.1}/s, physics {}, pacing {}; {:.3} s of simulated time dropped, {:.3} s owed); adapter {}",
                r.particles,
                r.look,
                r.frames,
                r.seconds,
                r.fps(),
                r.steps,
                r.steps as f64 / r.seconds.max(1e-9),
                if r.physics { "on" } else { "off" },
                if r.pacing { "on" } else { "off" },
                r.lost_seconds,
                r.debt_seconds,
                r.adapter
            );
            ExitCode::SUCCESS
        }
        None => {
            let look = flipbox::render::RenderSettings {
                color_mode: cli.color.into(),
                overlay: cli.overlay.into(),
                look: cli.look.into(),
                ..Default::default()
            };
            let capture = match (cli.screenshot, cli.record) {
                (Some(path), _) => flipbox::sandbox::Capture::Screenshot(path, cli.frames),
                (None, Some(path)) => {
                    let checked = flipbox::record::check_seconds(cli.seconds)
                        .and_then(|_| flipbox::record::check_target(&path));
                    if let Err(message) = checked {
                        eprintln!("error: {message}");
                        return ExitCode::from(2);
                    }
                    flipbox::sandbox::Capture::Clip(path, cli.seconds)
                }
                (None, None) => flipbox::sandbox::Capture::None,
            };
            let scene = match cli.scene_file {
                Some(path) if !path.is_file() => {
                    eprintln!("error: --scene-file {}: no such file", path.display());
                    return ExitCode::from(2);
                }
                Some(path) => {
                    // A capture has no one to fix the file while it waits: check it first (the
                    // interactive sandbox opens anyway, shows the error and reloads on a fix).
                    if !matches!(capture, flipbox::sandbox::Capture::None)
                        && let Err(message) = flipbox::scene_file::check_file(&path)
                    {
                        eprintln!("error: {message}");
                        return ExitCode::from(2);
                    }
                    flipbox::fluid::SceneSource::File(path)
                }
                None => flipbox::fluid::SceneSource::Builtin(cli.scene),
            };
            match flipbox::sandbox::run(scene, look, capture) {
                AppExit::Success => ExitCode::SUCCESS,
                AppExit::Error(code) => ExitCode::from(code.get()),
            }
        }
    }
}
