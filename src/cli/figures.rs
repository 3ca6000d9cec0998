//! The accuracy figures the README publishes, each measured at stated settings through
//! [`FluidPlugin`](crate::fluid::FluidPlugin).
//!
//! `flipbox bench` writes them to `figures.csv` (copied to `assets/bench/`), the README quotes
//! that file, and a test (`tests/published_figures.rs`) measures every row again at the same
//! settings and holds it to the published value: errors and losses may grow by at most 1.5×,
//! positions may move by at most 5%. Timings are benchmark figures, not test assertions (a
//! timed test on a shared CI machine proves nothing); they are in the other CSVs.

use super::run::builtin_app;
use crate::fluid::{FluidDiagnostics, FluidSettings};
use crate::sim::{SceneKind, StepDiagnostics};
use bevy::app::FixedMain;
use bevy::prelude::default;

/// How a figure may differ from its published value before the test fails.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bound {
    /// An error or a speed: at most 1.5× the published value.
    AtMostOneAndAHalf,
    /// A volume ratio: its distance from 1 at most 1.5× the published distance.
    DeviationFromOne,
    /// A position: within 5% of the published value.
    WithinFivePercent,
}

impl Bound {
    /// Whether `measured` honours the published `value`, with the reason if not.
    pub fn check(self, measured: f64, value: f64) -> Result<(), String> {
        let ok = match self {
            Bound::AtMostOneAndAHalf => measured <= 1.5 * value,
            Bound::DeviationFromOne => (measured - 1.0).abs() <= 1.5 * (value - 1.0).abs(),
            Bound::WithinFivePercent => (measured - value).abs() <= 0.05 * value.abs(),
        };
        if ok && measured.is_finite() {
            Ok(())
        } else {
            Err(format!(
                "measured {measured:.6}, published {value:.6}, bound {self:?}"
            ))
        }
    }
}

/// One published figure: what it is, at which settings, and how it is held.
#[derive(Clone, Copy, Debug)]
pub struct FigureSpec {
    /// Stable key (the first column of `figures.csv`).
    pub key: &'static str,
    /// What it means, for people.
    pub label: &'static str,
    /// How it is tested against the published value.
    pub bound: Bound,
}

/// Every published accuracy figure.
pub const FIGURES: [FigureSpec; 10] = [
    FigureSpec {
        key: "still_rms_speed_5_10s_res50",
        label: "still water (still, res 50): RMS speed, mean over 5-10 s, m/s",
        bound: Bound::AtMostOneAndAHalf,
    },
    FigureSpec {
        key: "slosh_volume_min_60s_res100",
        label: "slosh (res 100, APIC, separation 0.95, 60 s): lowest volume ratio",
        bound: Bound::DeviationFromOne,
    },
    FigureSpec {
        key: "slosh_volume_max_60s_res100",
        label: "slosh (res 100, APIC, separation 0.95, 60 s): highest volume ratio",
        bound: Bound::DeviationFromOne,
    },
    FigureSpec {
        key: "slosh_volume_drift_min_60s_res100",
        label: "slosh (res 100, APIC, separation 0.95, 60 s): lowest volume ratio over the first step's",
        bound: Bound::DeviationFromOne,
    },
    FigureSpec {
        key: "slosh_volume_drift_max_60s_res100",
        label: "slosh (res 100, APIC, separation 0.95, 60 s): highest volume ratio over the first step's",
        bound: Bound::DeviationFromOne,
    },
    FigureSpec {
        key: "dam_front_0.5s_res64",
        label: "dam break (res 64, APIC): front at t = 0.5 s, m",
        bound: Bound::WithinFivePercent,
    },
    FigureSpec {
        key: "dam_front_1.0s_res64",
        label: "dam break (res 64, APIC): front at t = 1.0 s, m",
        bound: Bound::WithinFivePercent,
    },
    FigureSpec {
        key: "dam_front_1.5s_res64",
        label: "dam break (res 64, APIC): front at t = 1.5 s, m",
        bound: Bound::WithinFivePercent,
    },
    FigureSpec {
        key: "tank_div_rms_pcg_res100",
        label: "tank (res 100, 240 steps, defaults): mean divergence RMS, 1/s",
        bound: Bound::AtMostOneAndAHalf,
    },
    FigureSpec {
        key: "tank_div_rms_sor50_res100",
        label: "tank (res 100, 240 steps, SOR 50): mean divergence RMS, 1/s",
        bound: Bound::AtMostOneAndAHalf,
    },
];

/// Runs `steps` fixed steps of `scene` with `settings` and returns every step's diagnostics.
fn history(
    settings: FluidSettings,
    scene: SceneKind,
    resolution: u32,
    steps: u64,
) -> Vec<StepDiagnostics> {
    let mut app = builtin_app(settings, scene, resolution);
    (0..steps)
        .map(|_| {
            app.world_mut().run_schedule(FixedMain);
            app.world().resource::<FluidDiagnostics>().last
        })
        .collect()
}

fn mean(h: &[StepDiagnostics], f: impl Fn(&StepDiagnostics) -> f32) -> f64 {
    h.iter().map(|d| f(d) as f64).sum::<f64>() / h.len().max(1) as f64
}

/// Measures every figure whose key starts with `prefix` (all with ""), as `(key, value)`.
pub fn measure(prefix: &str) -> Vec<(&'static str, f64)> {
    let wanted = |k: &str| k.starts_with(prefix) || prefix.starts_with(k);
    let mut out = Vec::new();
    if wanted("still") {
        // A mean over the second half of 10 s, not the last step's value: the water at rest
        // shimmers, and from one step to the next its RMS speed swings between about 2e-5 and
        // 2e-3 m/s, so a single step's value says more about the step than about the water.
        let h = history(FluidSettings::default(), SceneKind::Still, 50, 600);
        out.push((
            "still_rms_speed_5_10s_res50",
            mean(&h[300..], |d| d.rms_speed),
        ));
    }
    if wanted("slosh") {
        // The scene's own resolution and options (its file chooses APIC and ghost fluid).
        let h = history(FluidSettings::default(), SceneKind::Slosh, 100, 3600);
        let (lo, hi) = h.iter().fold((f32::MAX, f32::MIN), |(a, b), d| {
            (a.min(d.volume_ratio), b.max(d.volume_ratio))
        });
        out.push(("slosh_volume_min_60s_res100", lo as f64));
        out.push(("slosh_volume_max_60s_res100", hi as f64));
        // The volume measure clips each cell at the rest density, so water at exactly that
        // density on its starting lattice already reads 0.993 (the lattice aliases against the
        // cells, up to 3.8% over in some): what the water gains or loses over the minute is
        // its change from that first reading, as the speed/accuracy chart's drift takes it.
        let first = h.first().map_or(1.0, |d| d.volume_ratio) as f64;
        out.push(("slosh_volume_drift_min_60s_res100", lo as f64 / first));
        out.push(("slosh_volume_drift_max_60s_res100", hi as f64 / first));
    }
    if wanted("dam") {
        let h = history(FluidSettings::default(), SceneKind::DamBreak, 64, 90);
        for (key, step) in [
            ("dam_front_0.5s_res64", 30),
            ("dam_front_1.0s_res64", 60),
            ("dam_front_1.5s_res64", 90),
        ] {
            out.push((key, h[step - 1].front_x as f64));
        }
    }
    if wanted("tank_div_rms_pcg") {
        let h = history(FluidSettings::default(), SceneKind::Tank, 100, 240);
        out.push(("tank_div_rms_pcg_res100", mean(&h, |d| d.div_rms)));
    }
    if wanted("tank_div_rms_sor") {
        let sor = FluidSettings {
            use_sor: true,
            sor_iterations: 50,
            ..default()
        };
        let h = history(sor, SceneKind::Tank, 100, 240);
        out.push(("tank_div_rms_sor50_res100", mean(&h, |d| d.div_rms)));
    }
    out
}

/// `figures.csv`: key, value, label.
pub fn csv(values: &[(&'static str, f64)]) -> String {
    let mut out = String::from("figure,value,label\n");
    for (key, value) in values {
        let label = FIGURES
            .iter()
            .find(|f| f.key == *key)
            .map_or("", |f| f.label);
        out += &format!("{key},{value:.6e},\"{label}\"\n");
    }
    out
}

/// Parses `figures.csv` back into `(key, value)` pairs.
pub fn parse(text: &str) -> Result<Vec<(String, f64)>, String> {
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(n, line)| {
            let mut cols = line.splitn(3, ',');
            let key = cols.next().unwrap_or_default().to_string();
            let value = cols
                .next()
                .and_then(|v| v.parse::<f64>().ok())
                .ok_or_else(|| format!("line {}: no value in {line:?}", n + 2))?;
            Ok((key, value))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_accept_the_published_value_and_reject_one_and_a_half_times_worse() {
        assert!(Bound::AtMostOneAndAHalf.check(1.4e-3, 1e-3).is_ok());
        assert!(Bound::AtMostOneAndAHalf.check(1.6e-3, 1e-3).is_err());
        assert!(Bound::AtMostOneAndAHalf.check(f64::NAN, 1e-3).is_err());
        assert!(Bound::DeviationFromOne.check(0.985, 0.99).is_ok());
        assert!(Bound::DeviationFromOne.check(0.984, 0.99).is_err());
        assert!(Bound::WithinFivePercent.check(2.6, 2.5).is_ok());
        assert!(Bound::WithinFivePercent.check(2.7, 2.5).is_err());
    }

    #[test]
    fn csv_round_trips() {
        let values = [
            ("still_rms_speed_5_10s_res50", 4.8e-4),
            ("dam_front_0.5s_res64", 2.59),
        ];
        let parsed = parse(&csv(&values)).unwrap();
        assert_eq!(parsed.len(), 2);
        assert_eq!(parsed[0].0, "still_rms_speed_5_10s_res50");
        assert!((parsed[1].1 - 2.59).abs() < 1e-9);
    }
}
