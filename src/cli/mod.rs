//! The command line: no subcommand opens the sandbox; `run` simulates headless.

mod ablation;
mod accuracy;
pub mod bench;
mod charts;
pub mod figures;
mod points;
pub mod run;
pub mod scaling;

use crate::render::{ColorMode, Look, Overlay};
use crate::sim::{SceneKind, SloshMode};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// An interactive 2D FLIP water sandbox.
#[derive(Parser, Debug)]
#[command(name = "flipbox", version, about)]
pub struct Cli {
    /// Open the window, run this many frames, save a PNG screenshot to FILE and exit.
    #[arg(long, value_name = "FILE", conflicts_with = "record")]
    pub screenshot: Option<PathBuf>,
    /// Open the window, record `--seconds` of simulated time of the tank view as a GIF to FILE
    /// (which must not exist yet) and exit.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Length of the `--record` clip in simulated seconds (at most 60).
    #[arg(long, default_value_t = 5.0, requires = "record")]
    pub seconds: f32,
    /// Built-in scene to open in the sandbox or screenshot: tank, dam_break, still, slosh or
    /// float.
    #[arg(long, value_parser = parse_scene, default_value = "tank", conflicts_with = "scene_file")]
    pub scene: SceneKind,
    /// A scene file to open instead (RON, as `assets/scenes/*.ron`); saved edits reload it.
    #[arg(long, value_name = "PATH")]
    pub scene_file: Option<PathBuf>,
    /// Frames to render before the screenshot.
    #[arg(long, default_value_t = 90, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub frames: u32,
    /// Particle colouring to start with (the panel can change it).
    #[arg(long, value_enum, default_value_t = ColorArg::Speed)]
    pub color: ColorArg,
    /// Grid overlay to start with (the panel can change it).
    #[arg(long, value_enum, default_value_t = OverlayArg::Off)]
    pub overlay: OverlayArg,
    /// How to draw the water (the panel can change it).
    #[arg(long, value_enum, default_value_t = LookArg::Particles)]
    pub look: LookArg,
    /// What to do instead of opening the sandbox.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scene headless and report (and optionally log) its diagnostics.
    Run(run::RunArgs),
    /// Benchmark speed against accuracy and write CSVs and charts.
    Bench(bench::BenchArgs),
    /// Time the sandbox's drawing into an offscreen image (for GPUs without a display).
    RenderBench(RenderBenchArgs),
    /// Time the tank, stage by stage, against the number of compute threads.
    Scaling(scaling::ScalingArgs),
}

/// Pressure solver choice on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolverArg {
    /// Fixed-iteration SOR.
    Sor,
    /// Preconditioned conjugate gradient, to --tolerance (preconditioner: --preconditioner).
    Pcg,
}

/// PCG preconditioner on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PreconditionerArg {
    /// Geometric multigrid V-cycle.
    Multigrid,
    /// Modified incomplete Cholesky.
    Mic0,
}

/// Transfer choice on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransferArg {
    /// PIC/FLIP blend by --flip-ratio.
    Flip,
    /// Affine PIC.
    Apic,
}

/// Particle colouring on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorArg {
    /// By speed.
    Speed,
    /// By cell density against rest density.
    Density,
    /// By cell pressure.
    Pressure,
}

impl From<ColorArg> for ColorMode {
    fn from(a: ColorArg) -> Self {
        match a {
            ColorArg::Speed => ColorMode::Speed,
            ColorArg::Density => ColorMode::Density,
            ColorArg::Pressure => ColorMode::Pressure,
        }
    }
}

/// How the water is drawn, on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LookArg {
    /// Every particle as a soft round quad.
    Particles,
    /// One smooth body of water with a surface line, foam and spray.
    Liquid,
}

impl From<LookArg> for Look {
    fn from(a: LookArg) -> Self {
        match a {
            LookArg::Particles => Look::Particles,
            LookArg::Liquid => Look::Liquid,
        }
    }
}

/// Grid overlay on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum OverlayArg {
    /// None.
    Off,
    /// Fluid, air and solid cells.
    Cells,
    /// Pressure of fluid cells.
    Pressure,
}

impl From<OverlayArg> for Overlay {
    fn from(a: OverlayArg) -> Self {
        match a {
            OverlayArg::Off => Overlay::Off,
            OverlayArg::Cells => Overlay::CellTypes,
            OverlayArg::Pressure => Overlay::Pressure,
        }
    }
}

/// Slosh mode on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SloshArg {
    /// Sinusoidal tilt.
    Smooth,
    /// Square-wave tilt.
    Switch,
}

impl From<SloshArg> for SloshMode {
    fn from(a: SloshArg) -> Self {
        match a {
            SloshArg::Smooth => SloshMode::Smooth,
            SloshArg::Switch => SloshMode::Switch,
        }
    }
}

/// Parses a scene name for clap.
pub fn parse_scene(s: &str) -> Result<SceneKind, String> {
    s.parse()
}

/// Flags of `flipbox render-bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct RenderBenchArgs {
    /// Scene to draw.
    #[arg(long, value_parser = parse_scene, default_value = "tank")]
    pub scene: SceneKind,
    /// Cells across the tank height (tank: 100 gives 25,752 particles, 200 gives 106,908).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(8..=800))]
    pub res: u32,
    /// Frames to time after a 60-frame warm-up.
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub frames: u32,
    /// Draw only: pause the physics.
    #[arg(long)]
    pub paused: bool,
    /// Let the fixed loop catch up as far as Bevy allows (15 steps a frame) instead of pacing it.
    #[arg(long)]
    pub no_pacing: bool,
    /// How to draw the water.
    #[arg(long, value_enum, default_value_t = LookArg::Particles)]
    pub look: LookArg,
}
