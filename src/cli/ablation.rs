//! Which stage takes the waves' energy: the slosh measure of [`super::accuracy`] with one
//! setting changed at a time (issue #11's ablation).
//!
//! Water in a 1 m tank barely damps, so whatever makes the first sloshing mode die in a few
//! periods is numerical. Each row runs the `slosh` scene at res 50 with its sub-cell free
//! surface and PIC/FLIP (the scene's default until the accuracy chart moved it to res 100, then 150, and
//! APIC; res 50 is where the damping shows plainly), tilted 3° at once, and reports the amplitude kept after about five
//! periods and the period against linear theory; a long run of the scene's own sloshing gives
//! the lowest volume ratio, because a variant that keeps the wave by letting the water compress
//! is no answer.
//!
//! At res 50 one run's amplitude kept is chaotic: a 1% change of the solver's tolerance moves
//! it by up to 0.17 (0.17 to 0.36 for the defaults), as much as most variants differ. So each
//! row's amplitude and period are the means of [`KICK_RUNS`] runs whose particles start
//! jittered by a quarter radius (as the dam-break front's ensemble), seeds 1 to 16: their
//! standard error is about 0.02 for PIC/FLIP. With APIC and midpoint moves the runs scatter far
//! more (0.48 to 1.57 kept over 64 runs, a standard deviation of 0.24), so sixteen runs of that
//! line read 70% or 84% from one build of the separation to the next while 64 read 79% and 83%;
//! the tests of the midpoint rule and of separation run 64.

use super::accuracy::{history, slosh_kick_ensemble};
use super::charts::Chart;
use crate::fluid::{FluidSettings, SloshSettings};
use crate::sim::SceneKind;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Jittered runs of the slosh measure per variant.
pub const KICK_RUNS: u64 = 16;

/// One variant, measured.
#[derive(Clone, Debug, PartialEq)]
pub struct AblationRow {
    /// What was changed from the defaults.
    pub label: &'static str,
    /// Slosh amplitude kept after about five periods, fraction (mean of [`KICK_RUNS`] runs).
    pub kept: f32,
    /// Period error against linear theory, fraction (mean of [`KICK_RUNS`] runs).
    pub period_error: f32,
    /// Lowest volume ratio over the long sloshing run.
    pub volume_min: f32,
}

/// The variants: the defaults (with the slosh scene's sub-cell surface), then one change each.
pub fn variants() -> Vec<(&'static str, FluidSettings)> {
    let d = FluidSettings {
        sub_cell_surface: true,
        ..FluidSettings::default()
    };
    vec![
        ("defaults", d.clone()),
        (
            "separation off",
            FluidSettings {
                separation_iterations: 0,
                ..d.clone()
            },
        ),
        (
            "separation 6 passes",
            FluidSettings {
                separation_iterations: 6,
                ..d.clone()
            },
        ),
        (
            "FLIP 1.0",
            FluidSettings {
                flip_ratio: 1.0,
                ..d.clone()
            },
        ),
        (
            "APIC",
            FluidSettings {
                apic: true,
                ..d.clone()
            },
        ),
        (
            "APIC, separation off",
            FluidSettings {
                apic: true,
                separation_iterations: 0,
                ..d.clone()
            },
        ),
        (
            "separation distance 0.9",
            FluidSettings {
                separation_distance: 0.9,
                ..d.clone()
            },
        ),
        (
            "APIC, separation distance 0.9",
            FluidSettings {
                apic: true,
                separation_distance: 0.9,
                ..d.clone()
            },
        ),
        (
            "midpoint moves",
            FluidSettings {
                midpoint_advection: true,
                ..d.clone()
            },
        ),
        (
            "APIC, midpoint moves",
            FluidSettings {
                apic: true,
                midpoint_advection: true,
                ..d.clone()
            },
        ),
        (
            "drift compensation off",
            FluidSettings {
                drift_compensation: false,
                ..d.clone()
            },
        ),
        (
            "PCG 1e-4",
            FluidSettings {
                tolerance: 1e-4,
                ..d.clone()
            },
        ),
        (
            "cell-centre surface",
            FluidSettings {
                sub_cell_surface: false,
                ..d
            },
        ),
    ]
}

/// Measures `variants` at `resolution`, the slosh as the mean of `runs` jittered runs (seeds
/// `1..=runs`), with `volume_seconds` of the scene's own sloshing for the volume.
pub fn measure(
    variants: &[(&'static str, FluidSettings)],
    resolution: u32,
    runs: u64,
    volume_seconds: f64,
    mut progress: impl FnMut(&str),
) -> Result<Vec<AblationRow>, String> {
    let mut rows = Vec::new();
    for (label, settings) in variants {
        progress(&format!("ablation: {label}"));
        let kick = slosh_kick_ensemble(resolution, settings, runs)?;
        let sloshing = SloshSettings {
            enabled: true,
            ..SloshSettings::default()
        };
        let steps = (volume_seconds * 60.0) as u64;
        let long = history(
            SceneKind::Slosh,
            resolution,
            settings,
            Some(sloshing),
            steps,
        )?;
        let volume_min = long.iter().map(|d| d.volume_ratio).fold(f32::MAX, f32::min);
        rows.push(AblationRow {
            label,
            kept: kick.kept,
            period_error: kick.period_error,
            volume_min,
        });
    }
    Ok(rows)
}

/// The rows as CSV.
pub fn csv(rows: &[AblationRow]) -> String {
    let mut out = String::from("variant,slosh_kept,period_error,volume_min\n");
    for r in rows {
        out.push_str(&format!(
            "\"{}\",{:.4},{:.4},{:.4}\n",
            r.label, r.kept, r.period_error, r.volume_min
        ));
    }
    out
}

/// A panel's title, its value (percent) and the true value (100%).
type Panel = (&'static str, fn(&AblationRow) -> f32, f32);

/// Amplitude kept and lowest volume per variant, as horizontal bars.
pub struct AblationChart<'a>(pub &'a [AblationRow]);

impl Chart for AblationChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let n = self.0.len();
        let panels: [Panel; 2] = [
            (
                "slosh amplitude kept after 5 periods, % (res 50, mean of 16 runs)",
                |r| 100.0 * r.kept,
                100.0,
            ),
            (
                "lowest volume ratio over the long slosh run, %",
                |r| 100.0 * r.volume_min,
                100.0,
            ),
        ];
        for (area, (title, value, truth)) in root.split_evenly((1, 2)).iter().zip(panels) {
            let values: Vec<f32> = self.0.iter().map(value).collect();
            let hi = values.iter().fold(truth, |a, &v| a.max(v)) * 1.1;
            let lo = if truth == 100.0 && title.contains("volume") {
                values.iter().fold(100.0f32, |a, &v| a.min(v)).min(95.0) - 1.0
            } else {
                0.0
            };
            let labels: Vec<&str> = self.0.iter().map(|r| r.label).collect();
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 17))
                .margin(14)
                .x_label_area_size(34)
                .y_label_area_size(170)
                .build_cartesian_2d(lo..hi, (0..n).into_segmented())
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .disable_y_mesh()
                .y_labels(n)
                .y_label_formatter(&|y| match y {
                    SegmentValue::CenterOf(k) => labels.get(*k).copied().unwrap_or("").to_string(),
                    _ => String::new(),
                })
                .draw()
                .map_err(|e| e.to_string())?;
            let colour = RGBColor(31, 119, 180);
            chart
                .draw_series(values.iter().enumerate().map(|(k, &v)| {
                    let mut bar = Rectangle::new(
                        [
                            (lo, SegmentValue::Exact(k)),
                            (v, SegmentValue::Exact(k + 1)),
                        ],
                        colour.mix(if k == 0 { 0.9 } else { 0.55 }).filled(),
                    );
                    bar.set_margin(4, 4, 0, 0);
                    bar
                }))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    [
                        (truth, SegmentValue::Exact(0)),
                        (truth, SegmentValue::Exact(n)),
                    ],
                    BLACK.stroke_width(1),
                )))
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The named variants measured at res 50 over `runs` jittered runs each, with 20 s of
    /// sloshing for the volume.
    fn measured(names: &[&str], runs: u64) -> Vec<AblationRow> {
        let all = variants();
        let pick = |name: &&str| all.iter().find(|(l, _)| l == name).cloned().unwrap();
        measure(
            &names.iter().map(pick).collect::<Vec<_>>(),
            50,
            runs,
            20.0,
            |_| {},
        )
        .unwrap()
    }

    #[test]
    fn separation_is_what_damps_the_slosh_and_the_water_keeps_its_volume_either_way() {
        // Without separation the wave keeps more of its amplitude: 31% against 42% over 64
        // jittered runs each at res 50 (2026-12-25), where the first sixteen of them read 34%
        // against 48%. Sixteen runs against a margin of 0.1 was a coin toss on the next change
        // of bits: a try that cut the grid passes in sixteen chunks instead of eight read a
        // difference of 0.085 over sixteen runs (0.090 over 64). A sixteen-run mean of these
        // PIC/FLIP lines has a standard error of about 0.02 (module doc), a 64-run difference
        // about 0.014, so the test takes 64 runs and asks for 0.05, some four standard errors
        // below the difference measured...
        let rows = measured(&["defaults", "separation off"], 64);
        let (defaults, off) = (&rows[0], &rows[1]);
        assert!(
            off.kept > defaults.kept + 0.05,
            "kept {} with separation, {} without",
            defaults.kept,
            off.kept
        );
        // ...with the period still near linear theory...
        assert!(defaults.period_error.abs() < 0.03 && off.period_error.abs() < 0.03);
        // ...and, since one-cell holes in the water are fluid (no longer free surface that the
        // water around rushes into), the clumping without separation no longer costs volume:
        // 0.9895 against 0.9918 over the bench's 60 s (it was 0.870).
        for (row, name) in [(defaults, "defaults"), (off, "separation off")] {
            assert!(row.volume_min > 0.98, "{name}: volume {}", row.volume_min);
        }
        assert!(csv(&rows).lines().count() == 3);
    }

    #[test]
    fn midpoint_moves_keep_more_of_the_slosh_than_euler_moves_with_apic() {
        // Euler's steps along the particles' orbits take the wave's energy: with APIC, 62%
        // kept after five periods with Euler against 83% with the midpoint rule (64 runs each
        // at res 50, 2026-12-24; the difference's standard error 0.034), at the same period
        // and volume. Sixteen runs are too few for this line (see the module doc).
        let rows = measured(&["APIC", "APIC, midpoint moves"], 64);
        let (euler, midpoint) = (&rows[0], &rows[1]);
        assert!(
            midpoint.kept > euler.kept + 0.1,
            "kept {} with Euler moves, {} with midpoint moves",
            euler.kept,
            midpoint.kept
        );
        assert!(euler.period_error.abs() < 0.03 && midpoint.period_error.abs() < 0.03);
        assert!(midpoint.volume_min > 0.98, "volume {}", midpoint.volume_min);
    }
}
