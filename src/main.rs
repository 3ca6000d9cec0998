//! `flipbox`: the sandbox window, or a headless subcommand.

use clap::Parser;
use flipbox::cli::{Cli, Command, bench, run};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Run(args)) => match run::execute(&args) {
            Ok(summary) => {
                println!("{}", summary.report());
                ExitCode::SUCCESS
            }
            Err(message) => {
                eprintln!("error: {message}");
                ExitCode::from(2)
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
        None => {
            flipbox::sandbox::run(cli.scene, cli.screenshot, cli.frames);
            ExitCode::SUCCESS
        }
    }
}
