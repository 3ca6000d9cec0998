//! The accuracy rows as the bench writes them: `accuracy_resolution.csv` and its chart, one
//! panel per measure and one line per [`Treatment`].

use super::*;

/// The rows as CSV.
pub fn csv(rows: &[AccuracyRow]) -> String {
    let mut out = String::from(
        "resolution,surface,transfer,advection,separation_distance,slosh_runs,slosh_kept,slosh_kept_se,period_error,front_change_m,front_spread_m,still_rms_5_10s\n",
    );
    for r in rows {
        let (surface, transfer, advection) = r.treatment.csv_names();
        out.push_str(&format!(
            "{},{surface},{transfer},{advection},{},{},{:.4},{:.4},{:.4},{},{:.4},{:.4e}\n",
            r.resolution,
            r.treatment.settings().separation_distance,
            kick_runs(r.resolution),
            r.slosh_kept,
            r.slosh_kept_se,
            r.period_error,
            r.front_change.map_or("".into(), |f| format!("{f:.4}")),
            r.front_spread,
            r.still_rms
        ));
    }
    out
}

/// The four measures against resolution, one panel each, one line per treatment.
pub struct AccuracyChart<'a>(pub &'a [AccuracyRow]);

type Panel = (&'static str, fn(&AccuracyRow) -> Option<f32>, bool);

impl Chart for AccuracyChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let panels: [Panel; 4] = [
            (
                "slosh amplitude kept after 5 periods (mean of 4-16 runs), %",
                |r| Some(100.0 * r.slosh_kept),
                false,
            ),
            (
                "slosh period error vs linear theory, %",
                |r| Some(100.0 * r.period_error),
                false,
            ),
            (
                "dam-break front change from res/2 (4 runs), m",
                |r| r.front_change,
                true,
            ),
            (
                "still water RMS speed, mean over 5-10 s (8 jittered runs), m/s",
                |r| Some(r.still_rms),
                true,
            ),
        ];
        let res: Vec<u32> = {
            let mut v: Vec<u32> = self.0.iter().map(|r| r.resolution).collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        let (lo, hi) = (
            *res.first().unwrap_or(&25) as f32 * 0.8,
            *res.last().unwrap_or(&200) as f32 * 1.25,
        );
        for (area, (title, value, log)) in root.split_evenly((2, 2)).iter().zip(panels) {
            let series = |t: Treatment| -> Vec<(f32, f32)> {
                self.0
                    .iter()
                    .filter(|r| r.treatment == t)
                    .filter_map(|r| value(r).map(|v| (r.resolution as f32, v)))
                    .filter(|p| p.1.is_finite() && (!log || p.1 > 0.0))
                    .collect()
            };
            let lines: Vec<(Treatment, Vec<(f32, f32)>)> =
                Treatment::ALL.iter().map(|&t| (t, series(t))).collect();
            let all: Vec<f32> = lines
                .iter()
                .flat_map(|(_, pts)| pts.iter().map(|p| p.1))
                .collect();
            let (ymin, ymax) = all
                .iter()
                .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
            if all.is_empty() {
                continue;
            }
            let mut builder = ChartBuilder::on(area);
            builder
                .caption(title, ("sans-serif", 17))
                .margin(12)
                .x_label_area_size(34)
                .y_label_area_size(64);
            let ticks = res.clone();
            let x_fmt = move |x: &f32| {
                if ticks.iter().any(|&t| (t as f32 - x).abs() < 0.5) {
                    format!("{x:.0}")
                } else {
                    String::new()
                }
            };
            if log {
                let mut chart = builder
                    .build_cartesian_2d(
                        (lo..hi)
                            .log_scale()
                            .with_key_points(res.iter().map(|&r| r as f32).collect()),
                        (ymin * 0.5..ymax * 2.0).log_scale(),
                    )
                    .map_err(|e| e.to_string())?;
                chart
                    .configure_mesh()
                    .x_desc("resolution (cells across the tank height)")
                    .x_label_formatter(&x_fmt)
                    .y_label_formatter(&|y| format!("{y:.0e}"))
                    .draw()
                    .map_err(|e| e.to_string())?;
                // The lower panels' data fill them; the upper panels carry the legend.
                draw_lines(&mut chart, &lines)?;
            } else {
                let pad = ((ymax - ymin) * 0.15).max(0.5);
                let mut chart = builder
                    .build_cartesian_2d(
                        (lo..hi)
                            .log_scale()
                            .with_key_points(res.iter().map(|&r| r as f32).collect()),
                        (ymin - pad)..(ymax + pad),
                    )
                    .map_err(|e| e.to_string())?;
                chart
                    .configure_mesh()
                    .x_desc("resolution (cells across the tank height)")
                    .x_label_formatter(&x_fmt)
                    .draw()
                    .map_err(|e| e.to_string())?;
                draw_lines(&mut chart, &lines)?;
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::LowerRight)
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .draw()
                    .map_err(|e| e.to_string())?;
            }
        }
        root.present().map_err(|e| e.to_string())
    }
}

/// The treatments as lines with points, labelled for the legend.
fn draw_lines<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    lines: &[(Treatment, Vec<(f32, f32)>)],
) -> Result<(), String>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f32>,
    Y: Ranged<ValueType = f32>,
{
    for (treatment, pts) in lines {
        let (name, colour) = treatment.legend();
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour.stroke_width(2)));
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, colour.filled())))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}
