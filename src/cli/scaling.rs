//! `flipbox scaling`: ms per step, stage by stage, against the number of compute threads.
//!
//! Bevy's compute pool is sized once per process, so each thread count runs in a fresh
//! `flipbox run --threads N` (this same binary, the same systems) and its CSV and summary are
//! read back. Writes `scaling.csv` and the chart `scaling.svg` / `scaling.png`. With
//! `--from-csv` it only redraws the chart from a `scaling.csv` measured elsewhere (the device
//! machine's, say), so a published chart always comes from its CSV.

use crate::sim::StageTimes;
use clap::Args;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Flags of `flipbox scaling`.
#[derive(Args, Debug, Clone)]
pub struct ScalingArgs {
    /// Tank resolution (200 gives 106,908 particles).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(8..=800))]
    pub res: u32,
    /// Steps per run (the median is taken over steps 20 onwards).
    #[arg(long, default_value_t = 120, value_parser = clap::value_parser!(u64).range(25..=100_000))]
    pub steps: u64,
    /// Thread counts to run, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8,16")]
    pub threads: Vec<usize>,
    /// Folder for `scaling.csv` and the chart (created if missing).
    #[arg(long, default_value = "bench")]
    pub out: PathBuf,
    /// Redraw the chart into `--out` from this `scaling.csv` instead of running (`--res` names
    /// the chart); the CSV itself is never written.
    #[arg(long)]
    pub from_csv: Option<PathBuf>,
}

/// One run's result.
#[derive(Clone, Debug)]
pub struct ScalingRow {
    /// Compute threads.
    pub threads: usize,
    /// Median ms per step over steps 20 onwards.
    pub median_ms: f32,
    /// Mean ms per stage.
    pub stages: StageTimes,
}

/// The median of `step_ms` over rows 20 onwards of a `flipbox run` CSV.
fn median_step_ms(csv: &str) -> Option<f32> {
    let mut lines = csv.lines();
    let col = lines.next()?.split(',').position(|h| h == "step_ms")?;
    let v = lines
        .skip(20)
        .filter_map(|l| l.split(',').nth(col)?.parse().ok())
        .collect();
    super::points::upper_median(v)
}

/// Reads the "mean ms per stage: integrate 0.06, sort 0.52, …" line of a run summary.
fn parse_stages(summary: &str) -> Option<StageTimes> {
    let line = summary
        .lines()
        .find(|l| l.starts_with("mean ms per stage:"))?;
    let mut t = StageTimes::default();
    for part in line["mean ms per stage:".len()..].split(',') {
        let mut it = part.split_whitespace();
        let (name, value) = (it.next()?, it.next()?.parse::<f32>().ok()?);
        if let Some(slot) = stage_slot(&mut t, name) {
            *slot = value;
        }
    }
    Some(t)
}

/// The field of `t` for the stage called `name`, as the summary and the CSV spell it.
fn stage_slot<'a>(t: &'a mut StageTimes, name: &str) -> Option<&'a mut f32> {
    Some(match name {
        "integrate" => &mut t.integrate,
        "sort" => &mut t.sort,
        "separate" => &mut t.separate,
        "collide" => &mut t.collide,
        "to_grid" => &mut t.to_grid,
        "density" => &mut t.density,
        "project" => &mut t.project,
        "to_particles" => &mut t.to_particles,
        "diagnose" => &mut t.diagnose,
        _ => return None,
    })
}

/// Reads a `scaling.csv` as [`table`] writes it; the error names the line and what is wrong.
pub fn parse_table(csv: &str) -> Result<Vec<ScalingRow>, String> {
    let mut lines = csv.lines().enumerate();
    let header = table(&[]);
    let header = header.trim_end();
    match lines.next() {
        Some((_, h)) if h == header => {}
        Some((_, h)) => {
            return Err(format!(
                "line 1: expected the header `{}`, found `{h}`",
                header.trim_end()
            ));
        }
        None => return Err("the file is empty".to_string()),
    }
    let names: Vec<&str> = header.split(',').skip(2).collect();
    let mut rows = Vec::new();
    for (k, line) in lines.filter(|(_, l)| !l.trim().is_empty()) {
        let at = |what: String| format!("line {}: {what}", k + 1);
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != names.len() + 2 {
            return Err(at(format!(
                "{} fields, expected {}",
                fields.len(),
                names.len() + 2
            )));
        }
        let threads = fields[0]
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|n| (1..=1024).contains(n))
            .ok_or_else(|| {
                at(format!(
                    "threads `{}` is not a whole number in [1, 1024]",
                    fields[0]
                ))
            })?;
        let number = |name: &str, text: &str| {
            text.trim()
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite() && *v >= 0.0)
                .ok_or_else(|| at(format!("{name} `{text}` is not a time in ms")))
        };
        let median_ms = number("median_step_ms", fields[1])?;
        let mut stages = StageTimes::default();
        for (name, text) in names.iter().zip(&fields[2..]) {
            let value = number(name, text)?;
            if let Some(slot) = stage_slot(&mut stages, name) {
                *slot = value;
            }
        }
        rows.push(ScalingRow {
            threads,
            median_ms,
            stages,
        });
    }
    if rows.is_empty() {
        return Err("no rows after the header".to_string());
    }
    Ok(rows)
}

/// Runs the tank once per thread count and writes the CSV and chart, or with `--from-csv`
/// reads the rows back and writes only the chart; returns the table.
pub fn execute(args: &ScalingArgs) -> Result<String, String> {
    if args.threads.is_empty() || args.threads.iter().any(|&n| !(1..=1024).contains(&n)) {
        return Err(format!(
            "--threads {:?}: each must be a whole number in [1, 1024]",
            args.threads
        ));
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("--out {}: cannot create: {e}", args.out.display()))?;
    let rows = match &args.from_csv {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("--from-csv {}: cannot read: {e}", path.display()))?;
            parse_table(&text).map_err(|e| format!("--from-csv {}: {e}", path.display()))?
        }
        None => {
            let rows = run_each(args)?;
            std::fs::write(args.out.join("scaling.csv"), table(&rows))
                .map_err(|e| e.to_string())?;
            rows
        }
    };
    let title = format!("tank res {}: ms per step against compute threads", args.res);
    draw(
        &args.out.join("scaling.svg"),
        &args.out.join("scaling.png"),
        &title,
        &rows,
    )?;
    Ok(table(&rows))
}

/// One `flipbox run --threads N` of the tank per thread count, read back.
fn run_each(args: &ScalingArgs) -> Result<Vec<ScalingRow>, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this binary: {e}"))?;
    let mut rows = Vec::new();
    for &n in &args.threads {
        let csv =
            std::env::temp_dir().join(format!("flipbox-scaling-{}-{n}.csv", std::process::id()));
        let out = Command::new(&exe)
            .args(["run", "--scene", "tank", "--res", &args.res.to_string()])
            .args([
                "--steps",
                &args.steps.to_string(),
                "--threads",
                &n.to_string(),
            ])
            .arg("--csv")
            .arg(&csv)
            .arg("--force")
            .output()
            .map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
        let text = std::fs::read_to_string(&csv).unwrap_or_default();
        let _ = std::fs::remove_file(&csv);
        if !out.status.success() {
            return Err(format!(
                "the run with {n} threads failed: {}",
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        let summary = String::from_utf8_lossy(&out.stdout);
        let (Some(median_ms), Some(stages)) = (median_step_ms(&text), parse_stages(&summary))
        else {
            return Err(format!("cannot read the run with {n} threads"));
        };
        rows.push(ScalingRow {
            threads: n,
            median_ms,
            stages,
        });
    }
    Ok(rows)
}

/// `scaling.csv`: threads, median ms per step, then the mean of each stage.
pub fn table(rows: &[ScalingRow]) -> String {
    let mut out = String::from("threads,median_step_ms");
    for (name, _) in StageTimes::default().entries() {
        let _ = write!(out, ",{name}");
    }
    out.push('\n');
    for r in rows {
        let _ = write!(out, "{},{:.3}", r.threads, r.median_ms);
        for (_, v) in r.stages.entries() {
            let _ = write!(out, ",{v:.3}");
        }
        out.push('\n');
    }
    out
}

/// One distinct colour per stage (Tableau 10), so no two lines read alike.
const STAGE_COLOURS: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

fn draw(svg: &Path, png: &Path, title: &str, rows: &[ScalingRow]) -> Result<(), String> {
    fn one<DB: DrawingBackend>(
        root: DrawingArea<DB, plotters::coord::Shift>,
        title: &str,
        rows: &[ScalingRow],
    ) -> Result<(), String> {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let xmax = rows.iter().map(|r| r.threads).max().unwrap_or(1) as f32;
        let ymax = rows.iter().map(|r| r.median_ms).fold(1e-3, f32::max) * 1.3;
        let ymin = rows
            .iter()
            .flat_map(|r| r.stages.entries().map(|(_, v)| v))
            .filter(|v| *v > 0.0)
            .fold(ymax, f32::min)
            .max(1e-2)
            * 0.7;
        let threads: Vec<usize> = rows.iter().map(|r| r.threads).collect();
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(16)
            .x_label_area_size(40)
            .y_label_area_size(56)
            // Room on the right for the legend, clear of the lines; ticks at the thread counts
            // run (a log axis would otherwise put them at 1, 2, 5, 10, 20).
            .build_cartesian_2d(
                (0.8f32..xmax * 2.6)
                    .log_scale()
                    .with_key_points(threads.iter().map(|&t| t as f32).collect()),
                (ymin..ymax).log_scale(),
            )
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("compute threads")
            .y_desc("ms per step")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| super::charts::plain_label(*v))
            .draw()
            .map_err(|e| e.to_string())?;
        let mut series: Vec<(&str, Vec<(f32, f32)>)> = vec![(
            "median step",
            rows.iter()
                .map(|r| (r.threads as f32, r.median_ms))
                .collect(),
        )];
        for (k, (name, _)) in StageTimes::default().entries().iter().enumerate() {
            let pts: Vec<(f32, f32)> = rows
                .iter()
                .map(|r| (r.threads as f32, r.stages.entries()[k].1.max(1e-2)))
                .collect();
            series.push((name, pts));
        }
        for (k, (name, pts)) in series.into_iter().enumerate() {
            let colour = if k == 0 {
                BLACK.to_rgba()
            } else {
                let (r, g, b) = STAGE_COLOURS[(k - 1) % STAGE_COLOURS.len()];
                RGBColor(r, g, b).to_rgba()
            };
            let width = if k == 0 { 3 } else { 2 };
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(width)))
                .map_err(|e| e.to_string())?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 14, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, colour.filled())))
                .map_err(|e| e.to_string())?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    }
    plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        epaint_default_fonts::UBUNTU_LIGHT,
    )
    .map_err(|_| "cannot load the chart font".to_string())?;
    one(
        SVGBackend::new(svg, (1000, 700)).into_drawing_area(),
        title,
        rows,
    )?;
    one(
        BitMapBackend::new(png, (1000, 700)).into_drawing_area(),
        title,
        rows,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_summary_and_csv_read_back() {
        let summary = "x\nmean ms per stage: integrate 0.06, sort 0.52, separate 1.68, collide 0.55, to_grid 1.50, density 0.02, project 3.83, to_particles 1.08, diagnose 0.30\n";
        let t = parse_stages(summary).unwrap();
        assert_eq!((t.separate, t.project, t.diagnose), (1.68, 3.83, 0.30));
        let mut csv = String::from("step,step_ms\n");
        for k in 0..41 {
            csv += &format!("{k},{}\n", k as f32);
        }
        // Rows 20..=40 hold 20..=40: the median is 30.
        assert_eq!(median_step_ms(&csv), Some(30.0));
        assert!(parse_stages("nothing").is_none());
    }

    #[test]
    fn a_scaling_table_reads_back_and_bad_ones_name_the_line() {
        let mut stages = StageTimes::default();
        (stages.separate, stages.project) = (2.5, 7.25);
        let rows = [1, 16].map(|threads| ScalingRow {
            threads,
            median_ms: 20.0 / threads as f32,
            stages,
        });
        let csv = table(&rows);
        let back = parse_table(&csv).unwrap();
        assert_eq!(table(&back), csv);
        assert_eq!((back[1].threads, back[1].stages.project), (16, 7.25));
        let header = csv.lines().next().unwrap();
        for (bad, says) in [
            (String::new(), "empty"),
            ("threads,ms\n1,2\n".to_string(), "line 1"),
            (format!("{header}\n"), "no rows"),
            (
                format!("{header}\n0,1,1,1,1,1,1,1,1,1,1\n"),
                "line 2: threads",
            ),
            (
                format!("{header}\n1,1,1,1,1,1,1,nan,1,1,1\n"),
                "line 2: density",
            ),
            (format!("{header}\n1,1,1\n"), "line 2: 3 fields"),
        ] {
            let err = parse_table(&bad).unwrap_err();
            assert!(err.contains(says), "{bad:?}: {err}");
        }
    }
}
