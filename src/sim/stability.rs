//! The stability matrix: the tank with a dragged obstacle under the settings where FLIP
//! solvers usually fail.
//!
//! Each case runs the `tank` scene for a while with the obstacle swept back and forth through the
//! water (as a user drags it) and records the worst speed, the volume band, leaks and NaN. The
//! defaults must stay bounded; the known-bad settings must be *visible* in the diagnostics
//! (volume loss, divergence) rather than corrupt the state silently.

use super::sweep::SweepPath;
use super::{PressureSolver, Scene, Simulation, StepDiagnostics};

/// One failure-prone setting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StabilityCase {
    /// Our defaults (PCG, FLIP 0.9, drift compensation, 2 separation passes), drag at 4 m/s.
    Defaults,
    /// Pure FLIP.
    PureFlip,
    /// A 0.1 s step (10 FPS physics).
    LargeStep,
    /// SOR with 5 iterations.
    Sor5,
    /// SOR with 20 iterations.
    Sor20,
    /// No drift compensation.
    NoDrift,
    /// No particle separation.
    NoSeparation,
    /// The obstacle dragged at 20 m/s.
    FastObstacle,
}

impl StabilityCase {
    /// Every case, in table order.
    pub const ALL: [StabilityCase; 8] = [
        StabilityCase::Defaults,
        StabilityCase::PureFlip,
        StabilityCase::LargeStep,
        StabilityCase::Sor5,
        StabilityCase::Sor20,
        StabilityCase::NoDrift,
        StabilityCase::NoSeparation,
        StabilityCase::FastObstacle,
    ];

    /// Row label.
    pub fn label(self) -> &'static str {
        match self {
            StabilityCase::Defaults => "defaults (pcg, flip 0.9)",
            StabilityCase::PureFlip => "flip_ratio 1.0",
            StabilityCase::LargeStep => "dt 1/10 s",
            StabilityCase::Sor5 => "sor 5 iterations",
            StabilityCase::Sor20 => "sor 20 iterations",
            StabilityCase::NoDrift => "drift compensation off",
            StabilityCase::NoSeparation => "separation off",
            StabilityCase::FastObstacle => "obstacle at 20 m/s",
        }
    }
}

/// What one case measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StabilityRow {
    /// The case.
    pub case: StabilityCase,
    /// Largest particle speed seen, m/s.
    pub max_speed: f32,
    /// Lowest and highest volume ratio.
    pub volume: (f32, f32),
    /// Volume ratio at the end.
    pub final_volume: f32,
    /// Mean divergence RMS after projection, 1/s.
    pub div_rms: f32,
    /// Leaks counted over the whole run.
    pub leaks: usize,
    /// Non-finite particles found over the whole run.
    pub non_finite: usize,
    /// Whether any step produced NaN.
    pub nan: bool,
    /// Most sub-steps in a step.
    pub substeps: u32,
    /// Mean wall time per step, ms.
    pub step_ms: f32,
}

/// Runs one case for `seconds` of simulated time on `tank` (the `tank` scene at the resolution
/// wanted; its first obstacle is the one dragged).
pub fn run_case(case: StabilityCase, tank: Scene, seconds: f32) -> StabilityRow {
    let mut sim = Simulation::new(tank);
    let mut dt = 1.0 / 60.0;
    let mut drag_speed = 4.0;
    match case {
        StabilityCase::Defaults => {}
        StabilityCase::PureFlip => sim.params.flip_ratio = 1.0,
        StabilityCase::LargeStep => dt = 0.1,
        StabilityCase::Sor5 | StabilityCase::Sor20 => {
            sim.params.solver = PressureSolver::Sor;
            sim.params.sor_iterations = if case == StabilityCase::Sor5 { 5 } else { 20 };
        }
        StabilityCase::NoDrift => sim.params.drift_compensation = false,
        StabilityCase::NoSeparation => sim.params.separation_iterations = 0,
        StabilityCase::FastObstacle => drag_speed = 20.0,
    }
    // The drag: back and forth along a line through the water, like a hand on the mouse.
    let grid = &sim.state.grid;
    let mut path = SweepPath::across(
        grid.interior_min(),
        grid.interior_size(),
        sim.obstacles[0].position,
        drag_speed,
    );
    let steps = (seconds / dt).round() as usize;
    let mut history: Vec<StepDiagnostics> = Vec::with_capacity(steps);
    for _ in 0..steps {
        let target = path.advance(dt);
        let o = &mut sim.obstacles[0];
        o.velocity = (target - o.position) / dt;
        history.push(*sim.step(dt));
    }
    let n = history.len().max(1) as f32;
    StabilityRow {
        case,
        max_speed: history.iter().map(|d| d.max_speed).fold(0.0, f32::max),
        volume: history.iter().fold((f32::MAX, f32::MIN), |(lo, hi), d| {
            (lo.min(d.volume_ratio), hi.max(d.volume_ratio))
        }),
        final_volume: history.last().map(|d| d.volume_ratio).unwrap_or(0.0),
        div_rms: history.iter().map(|d| d.div_rms).sum::<f32>() / n,
        leaks: history.iter().map(|d| d.leaks).sum(),
        non_finite: history.iter().map(|d| d.non_finite).sum(),
        nan: history.iter().any(|d| d.has_nan()),
        substeps: history.iter().map(|d| d.substeps).max().unwrap_or(0),
        step_ms: history.iter().map(|d| d.step_ms).sum::<f32>() / n,
    }
}

/// One row read back from [`table`]'s Markdown: `(label, max speed, volume min, volume max,
/// final volume, div RMS, leaks, non-finite)`.
pub type PublishedRow = (String, f32, f32, f32, f32, f32, usize, usize);

/// Reads the rows of a table written by [`table`].
pub fn parse_table(text: &str) -> Result<Vec<PublishedRow>, String> {
    text.lines()
        .skip(2)
        .filter(|l| l.starts_with('|'))
        .map(|line| {
            let cols: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            let bad = || format!("cannot read stability row {line:?}");
            if cols.len() < 9 {
                return Err(bad());
            }
            let f = |s: &str| s.parse::<f32>().map_err(|_| bad());
            let (lo, hi) = cols[2].split_once("..").ok_or_else(bad)?;
            Ok((
                cols[0].to_string(),
                f(cols[1])?,
                f(lo)?,
                f(hi)?,
                f(cols[3])?,
                f(cols[4])?,
                cols[5].parse().map_err(|_| bad())?,
                cols[6].parse().map_err(|_| bad())?,
            ))
        })
        .collect()
}

/// The rows as a Markdown table.
pub fn table(rows: &[StabilityRow]) -> String {
    let mut out = String::from(
        "| setting | max speed m/s | volume min..max | final volume | div RMS 1/s | leaks | non-finite | max sub-steps | ms/step |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        out += &format!(
            "| {} | {:.2} | {:.4}..{:.4} | {:.4} | {:.2e} | {} | {} | {} | {:.2} |\n",
            r.case.label(),
            r.max_speed,
            r.volume.0,
            r.volume.1,
            r.final_volume,
            r.div_rms,
            r.leaks,
            r.non_finite,
            r.substeps,
            r.step_ms
        );
    }
    out
}
