//! The charts of `flipbox bench`: speed against accuracy, step rate against particle count, and
//! where a step's time goes, each drawn to SVG and PNG through one [`Chart`] trait.
//!
//! Counts read as `1k / 10k / 100k` ([`count_label`]), and point labels are placed where they
//! overlap neither each other nor a point ([`LabelPlacer`]), with a leader line when a label had
//! to move away from its point.

use super::points::{Config, Measured};
use crate::sim::StageTimes;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Indices of the points not dominated in (x, y), sorted by x.
pub(super) fn pareto(points: &[(f32, f32)]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite())
        .collect();
    idx.sort_by(|&a, &b| points[a].0.total_cmp(&points[b].0));
    let mut best = f32::MAX;
    idx.into_iter()
        .filter(|&i| {
            let keep = points[i].1 < best;
            if keep {
                best = points[i].1;
            }
            keep
        })
        .collect()
}

type Draw<'a, DB> = &'a DrawingArea<DB, Shift>;

/// A count as people write it on an axis: `250`, `1k`, `2.5k`, `10k`, `1M`.
pub(super) fn count_label(v: f32) -> String {
    let trim = |x: f32| {
        let s = format!("{x:.1}");
        s.strip_suffix(".0").map(str::to_owned).unwrap_or(s)
    };
    match v.abs() {
        a if a >= 1e6 => format!("{}M", trim(v / 1e6)),
        a if a >= 1e3 => format!("{}k", trim(v / 1e3)),
        _ => trim(v),
    }
}

/// A plain number for a log axis: `0.5`, `2`, `10`, `100` (no trailing `.0`).
pub(super) fn plain_label(v: f32) -> String {
    if v >= 1.0 {
        format!("{}", v.round())
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').to_owned()
    }
}

/// A pixel rectangle `(x0, y0, x1, y1)`.
type Rect = (i32, i32, i32, i32);

fn overlaps(a: Rect, b: Rect) -> bool {
    a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3
}

/// Greedy placement of point labels in pixel space: each label takes the first spot around its
/// point, nearest first, that overlaps no placed label, no point marker and stays inside the
/// plot.
pub(super) struct LabelPlacer {
    bounds: Rect,
    taken: Vec<Rect>,
    font_px: i32,
}

impl LabelPlacer {
    /// A placer for a plot covering `bounds`, whose points (with marker radius `r`) are
    /// `points`.
    pub(super) fn new(bounds: Rect, points: &[(i32, i32)], r: i32, font_px: i32) -> Self {
        let taken = points
            .iter()
            .map(|&(x, y)| (x - r, y - r, x + r, y + r))
            .collect();
        Self {
            bounds,
            taken,
            font_px,
        }
    }

    /// Width and height a label of `text` takes, px (sans-serif at this size: about 0.55 em a
    /// character).
    fn size(&self, text: &str) -> (i32, i32) {
        let w = (text.chars().count() as f32 * self.font_px as f32 * 0.55).ceil() as i32;
        (w + 2, self.font_px + 2)
    }

    /// Where the top-left of `text` goes for a point at `p`, or `None` if no free spot is left.
    pub(super) fn place(&mut self, p: (i32, i32), text: &str) -> Option<(i32, i32)> {
        let (w, h) = self.size(text);
        let b = self.bounds;
        for ring in 1..=8 {
            let d = 6 * ring;
            // Right, left, above, below, then the diagonals.
            let spots = [
                (p.0 + d, p.1 - h / 2),
                (p.0 - d - w, p.1 - h / 2),
                (p.0 - w / 2, p.1 - d - h),
                (p.0 - w / 2, p.1 + d),
                (p.0 + d, p.1 - d - h),
                (p.0 + d, p.1 + d),
                (p.0 - d - w, p.1 - d - h),
                (p.0 - d - w, p.1 + d),
            ];
            for (x, y) in spots {
                let r = (x, y, x + w, y + h);
                let inside = r.0 >= b.0 && r.1 >= b.1 && r.2 <= b.2 && r.3 <= b.3;
                if inside && !self.taken.iter().any(|&t| overlaps(t, r)) {
                    self.taken.push(r);
                    return Some((x, y));
                }
            }
        }
        None
    }
}

/// Reads one error figure off a measurement.
type Metric = fn(&Measured) -> f32;

fn log_range(values: impl Iterator<Item = f32>) -> std::ops::Range<f32> {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f32::MAX, f32::MIN), |(a, b), v| (a.min(v), b.max(v)));
    if lo > hi {
        1e-6..1.0
    } else {
        lo * 0.5..hi * 2.0
    }
}

fn draw_speed_accuracy<DB: DrawingBackend>(
    root: Draw<DB>,
    configs: &[Config],
    m: &[Measured],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((2, 2));
    let metrics: [(&str, Metric); 4] = [
        ("divergence RMS after projection (1/s)", |m| m.div_rms),
        ("volume drift over the slosh run", |m| {
            m.volume_drift.max(1e-6)
        }),
        (
            "still-water RMS speed, mean over its second half (m/s)",
            |m| m.still_rms.max(1e-9),
        ),
        ("dam-break front error at 0.5 s (m)", |m| {
            m.front_error.max(1e-4)
        }),
    ];
    for (panel, (name, f)) in panels.iter().zip(metrics) {
        let pts: Vec<(f32, f32)> = m.iter().map(|m| (m.ms_per_step, f(m))).collect();
        let mut chart = ChartBuilder::on(panel)
            .caption(name, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(
                log_range(pts.iter().map(|p| p.0)).log_scale(),
                log_range(pts.iter().map(|p| p.1)).log_scale(),
            )
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("ms per step (tank)")
            .x_label_formatter(&|v| plain_label(*v))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(|e| e.to_string())?;
        let front: Vec<(f32, f32)> = pareto(&pts).into_iter().map(|i| pts[i]).collect();
        chart
            .draw_series(LineSeries::new(front, RED.stroke_width(2)))
            .map_err(|e| e.to_string())?;
        for ((c, &(x, y)), colour) in configs
            .iter()
            .zip(&pts)
            .zip(configs.iter().map(|c| group_colour(c.group)))
        {
            let size = if c.is_default { 8 } else { 5 };
            chart
                .draw_series(std::iter::once(Circle::new((x, y), size, colour.filled())))
                .map_err(|e| e.to_string())?;
        }
        // Labels go where they overlap nothing, in pixels of this panel.
        let base = panel.get_base_pixel();
        let local = |p: (i32, i32)| (p.0 - base.0, p.1 - base.1);
        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let bounds = (
            xr.start - base.0,
            yr.start - base.1,
            xr.end - base.0,
            yr.end - base.1,
        );
        let at: Vec<(i32, i32)> = pts
            .iter()
            .map(|&p| local(chart.backend_coord(&p)))
            .collect();
        let mut placer = LabelPlacer::new(bounds, &at, 9, 12);
        // The default first, so it keeps the best spot.
        let mut order: Vec<usize> = (0..configs.len()).collect();
        order.sort_by_key(|&k| !configs[k].is_default);
        for k in order {
            let text = &configs[k].label;
            let Some(spot) = placer.place(at[k], text) else {
                continue;
            };
            let colour = group_colour(configs[k].group);
            let (w, h) = placer.size(text);
            let centre = (spot.0 + w / 2, spot.1 + h / 2);
            let far = (centre.0 - at[k].0).abs() > w / 2 + 8 || (centre.1 - at[k].1).abs() > h;
            if far {
                let end = (
                    centre.0.clamp(spot.0, spot.0 + w),
                    centre.1.clamp(spot.1, spot.1 + h),
                );
                panel
                    .draw(&PathElement::new([at[k], end], colour.mix(0.6)))
                    .map_err(|e| e.to_string())?;
            }
            panel
                .draw(&Text::new(
                    text.clone(),
                    spot,
                    ("sans-serif", 12).into_font(),
                ))
                .map_err(|e| e.to_string())?;
        }
    }
    root.present().map_err(|e| e.to_string())
}

fn group_colour(group: &str) -> RGBColor {
    match group {
        "solver" => RGBColor(31, 119, 180),
        "transfer" => RGBColor(44, 160, 44),
        "substeps" => RGBColor(148, 103, 189),
        "boundary" => RGBColor(140, 86, 75),
        "advection" => RGBColor(227, 119, 194),
        _ => RGBColor(255, 127, 14),
    }
}

/// `(series label, [(particles, steps per second)])`.
pub(super) type RateSeries = Vec<(String, Vec<(f32, f32)>)>;

fn draw_rates<DB: DrawingBackend>(
    root: Draw<DB>,
    grids: &RateSeries,
    modes: &RateSeries,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly((1, 2));
    for (panel, (title, series)) in panels.iter().zip([
        ("grid sizes (all physics)", grids),
        ("physics modes (res 100)", modes),
    ]) {
        let xs = series.iter().flat_map(|s| s.1.iter().map(|p| p.0));
        let ys = series
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.1))
            .chain([60.0]);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("fixed steps per second vs particles: {title}"),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(log_range(xs).log_scale(), log_range(ys).log_scale())
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("particles")
            .y_desc("steps / s")
            .x_label_formatter(&|v| count_label(*v))
            .y_label_formatter(&|v| plain_label(*v))
            .draw()
            .map_err(|e| e.to_string())?;
        let (x0, x1) = (chart.x_range().start, chart.x_range().end);
        chart
            .draw_series(LineSeries::new(
                [(x0, 60.0), (x1, 60.0)],
                BLACK.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?
            .label("60 steps/s")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK));
        for (k, (label, pts)) in series.iter().enumerate() {
            let colour = Palette99::pick(k).to_rgba();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)).point_size(3))
                .map_err(|e| e.to_string())?
                .label(label.clone())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 16, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

fn draw_stages<DB: DrawingBackend>(
    root: Draw<DB>,
    rows: &[(u32, usize, StageTimes)],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let top = rows.iter().map(|r| r.2.total()).fold(0.0, f32::max) * 1.15;
    let mut chart = ChartBuilder::on(root)
        .caption(
            "where a step's time goes (tank, defaults)",
            ("sans-serif", 20),
        )
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f32..rows.len() as f32, 0f32..top.max(1e-3))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc("ms per step")
        .draw()
        .map_err(|e| e.to_string())?;
    // Each bar is labelled with its resolution, particle count and total above it.
    chart
        .draw_series(rows.iter().enumerate().map(|(k, r)| {
            Text::new(
                format!(
                    "res {}: {} particles, {:.1} ms",
                    r.0,
                    count_label(r.1 as f32),
                    r.2.total()
                ),
                (k as f32 + 0.2, r.2.total() + top * 0.02),
                ("sans-serif", 15).into_font(),
            )
        }))
        .map_err(|e| e.to_string())?;
    let names: Vec<&str> = StageTimes::default()
        .entries()
        .iter()
        .map(|e| e.0)
        .collect();
    for (s, name) in names.iter().enumerate() {
        let colour = Palette99::pick(s).to_rgba();
        let bars: Vec<Rectangle<(f32, f32)>> = rows
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let e = r.2.entries();
                let below: f32 = e[..s].iter().map(|e| e.1).sum();
                Rectangle::new(
                    [(k as f32 + 0.2, below), (k as f32 + 0.8, below + e[s].1)],
                    colour.filled(),
                )
            })
            .collect();
        chart
            .draw_series(bars)
            .map_err(|e| e.to_string())?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// A chart that can draw itself on any plotters backend.
pub(super) trait Chart {
    fn draw<DB: DrawingBackend>(&self, root: Draw<DB>) -> Result<(), String>;
}

pub(super) struct SpeedAccuracy<'a>(pub &'a [Config], pub &'a [Measured]);
pub(super) struct StepRates<'a>(pub &'a RateSeries, pub &'a RateSeries);
pub(super) struct Stages<'a>(pub &'a [(u32, usize, StageTimes)]);

impl Chart for SpeedAccuracy<'_> {
    fn draw<DB: DrawingBackend>(&self, root: Draw<DB>) -> Result<(), String> {
        draw_speed_accuracy(root, self.0, self.1)
    }
}

impl Chart for StepRates<'_> {
    fn draw<DB: DrawingBackend>(&self, root: Draw<DB>) -> Result<(), String> {
        draw_rates(root, self.0, self.1)
    }
}

impl Chart for Stages<'_> {
    fn draw<DB: DrawingBackend>(&self, root: Draw<DB>) -> Result<(), String> {
        draw_stages(root, self.0)
    }
}

/// Draws one chart as both `name.svg` and `name.png`.
pub(super) fn both(
    out: &Path,
    name: &str,
    size: (u32, u32),
    chart: &impl Chart,
) -> Result<(), String> {
    chart.draw(&SVGBackend::new(&out.join(format!("{name}.svg")), size).into_drawing_area())?;
    chart.draw(&BitMapBackend::new(&out.join(format!("{name}.png")), size).into_drawing_area())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_read_as_thousands_and_millions() {
        assert_eq!(count_label(250.0), "250");
        assert_eq!(count_label(1000.0), "1k");
        assert_eq!(count_label(2500.0), "2.5k");
        assert_eq!(count_label(10_000.0), "10k");
        assert_eq!(count_label(106_908.0), "106.9k");
        assert_eq!(count_label(1_000_000.0), "1M");
        assert_eq!(plain_label(100.0), "100");
        assert_eq!(plain_label(0.5), "0.5");
    }

    #[test]
    fn crowded_labels_never_overlap_each_other_or_a_point() {
        // Twelve points in a tight cluster, each with a long label.
        let points: Vec<(i32, i32)> = (0..12).map(|k| (300 + 3 * k, 200 + 2 * (k % 3))).collect();
        let mut placer = LabelPlacer::new((0, 0, 800, 500), &points, 6, 12);
        let mut boxes = Vec::new();
        for (k, &p) in points.iter().enumerate() {
            let text = format!("pcg 1e-{k} (default)");
            let (x, y) = placer.place(p, &text).expect("room is left on the plot");
            let (w, h) = placer.size(&text);
            boxes.push((x, y, x + w, y + h));
        }
        for (i, a) in boxes.iter().enumerate() {
            for b in &boxes[i + 1..] {
                assert!(!overlaps(*a, *b), "{a:?} overlaps {b:?}");
            }
            for &(x, y) in &points {
                assert!(
                    !overlaps(*a, (x - 6, y - 6, x + 6, y + 6)),
                    "{a:?} covers a point"
                );
            }
            assert!(a.0 >= 0 && a.1 >= 0 && a.2 <= 800 && a.3 <= 500);
        }
    }
}
