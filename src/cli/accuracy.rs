//! Accuracy against resolution: what each grid size costs the water, with the free surface at
//! its cell's air centre and inside its cell (ghost fluid), the latter with APIC (Jiang et
//! al. 2015) instead of the PIC/FLIP blend, and that again with separation pushing only pairs
//! closer than 0.95 diameters, and that again with the particles moved by the midpoint rule
//! through the grid's velocity (Zhu & Bridson 2005), for choosing a scene's resolution and
//! options.
//!
//! Four measures, each from headless runs of a built-in scene through the sandbox's systems:
//! - **slosh kept**: the `slosh` tank tilted 3° at once (switch mode, period 1000 s), then left
//!   to slosh; the peak-to-peak of the left-minus-right surface over 6.0–7.2 s against 0–1.2 s.
//!   Water in a 1 m tank barely damps, so 100% is the truth. One run is chaotic at coarse
//!   grids (at res 50 a 1% change of the solver's tolerance moves it from 17% to 36%), so each
//!   point is the mean of [`kick_runs`] runs from jittered starts, and the CSV gives its
//!   standard error;
//! - **period error**: the first mode's period from the autocorrelation of that signal, against
//!   linear theory (`resonant_period`: 1.1817 s), averaged over the same runs;
//! - **front change**: the RMS change of the dam-break front over its first second from the
//!   resolution half as fine (it should shrink as the grid refines). Each front is the mean of
//!   [`FRONT_RUNS`] runs whose particles start moved by up to a quarter radius, and the CSV
//!   gives the runs' spread about it: one run's tongue breaks up differently from the next,
//!   and a change below that spread is sampling noise, not resolution;
//! - **still RMS**: the RMS speed of still water, averaged over 5–10 s and over [`STILL_RUNS`]
//!   runs from jittered starts. Water at rest shimmers: one step's RMS speed swings by two
//!   orders of magnitude from the next, so a single step (as this chart once took, the last of
//!   10 s) says more about the step than the water; and water that starts on its lattice can
//!   stay ordered where real water would not (with separation below 0.9 diameters the lattice
//!   is never pushed: 9e-5 m/s at res 50 from it, 8e-4 from jittered starts).

use super::charts::Chart;
use super::run::headless_app;
use crate::fluid::FluidSystems;
use crate::fluid::{
    FluidDiagnostics, FluidGrid, FluidSettings, Position, SceneSettings, SloshSettings,
};
use crate::sim::scene::{jitter, resonant_period};
use crate::sim::{SceneKind, StepDiagnostics};
use bevy::app::FixedMain;
use bevy::prelude::{FixedUpdate, IntoScheduleConfigs, Query, Res};
use plotters::coord::Shift;
use plotters::prelude::*;

mod output;
pub use output::{AccuracyChart, csv};
/// Dam-break runs per resolution and treatment, each from its own jittered start.
pub const FRONT_RUNS: u64 = 4;
/// Fixed steps of the dam-break front measure: its first second.
const FRONT_STEPS: u64 = 60;
/// Fixed steps of the still-water run (10 s); its RMS speed is averaged over the second half.
const STILL_STEPS: usize = 600;
/// Still-water runs per point, each from its own jittered start; their mean is the figure.
pub const STILL_RUNS: u64 = 8;

/// Jittered slosh runs per point at `resolution`: 16 up to res 100, where one run is chaotic
/// (at res 100 the unjittered run kept 69–82% as the solver's tolerance moved by 3%), fewer
/// as the grid refines and the runs cost more (10 at res 150, 8 at res 200): a standard error
/// of one to two points.
pub fn kick_runs(resolution: u32) -> u64 {
    (1600 / resolution.max(1) as u64).clamp(4, 16)
}

/// A free-surface treatment and transfer: one line on the chart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Treatment {
    /// Surface at the air cell's centre, PIC/FLIP 0.9 (the global defaults).
    Cell,
    /// Surface inside its cell (ghost fluid), PIC/FLIP 0.9.
    SubCell,
    /// Surface inside its cell, APIC.
    SubCellApic,
    /// Surface inside its cell, APIC, and separation only below [`LOOSE_SEPARATION`] diameters
    /// (the `slosh` scene's choice).
    SubCellApicLoose,
    /// [`Treatment::SubCellApicLoose`] with midpoint moves (`sim::advection`).
    SubCellApicLooseMidpoint,
}

/// The separation distance of [`Treatment::SubCellApicLoose`], in particle diameters.
pub const LOOSE_SEPARATION: f32 = 0.95;

impl Treatment {
    /// Every treatment, in chart order.
    pub const ALL: [Treatment; 5] = [
        Treatment::Cell,
        Treatment::SubCell,
        Treatment::SubCellApic,
        Treatment::SubCellApicLoose,
        Treatment::SubCellApicLooseMidpoint,
    ];

    /// The defaults with this treatment.
    pub fn settings(self) -> FluidSettings {
        let defaults = FluidSettings::default();
        let loose = matches!(
            self,
            Treatment::SubCellApicLoose | Treatment::SubCellApicLooseMidpoint
        );
        FluidSettings {
            sub_cell_surface: self != Treatment::Cell,
            apic: loose || self == Treatment::SubCellApic,
            separation_distance: if loose {
                LOOSE_SEPARATION
            } else {
                defaults.separation_distance
            },
            midpoint_advection: self == Treatment::SubCellApicLooseMidpoint,
            ..defaults
        }
    }

    /// `(surface, transfer, advection)` as the CSV writes them.
    fn csv_names(self) -> (&'static str, &'static str, &'static str) {
        match self {
            Treatment::Cell => ("cell", "flip", "euler"),
            Treatment::SubCell => ("sub-cell", "flip", "euler"),
            Treatment::SubCellApic | Treatment::SubCellApicLoose => ("sub-cell", "apic", "euler"),
            Treatment::SubCellApicLooseMidpoint => ("sub-cell", "apic", "midpoint"),
        }
    }

    /// The legend's words and the line's colour.
    fn legend(self) -> (&'static str, RGBColor) {
        match self {
            Treatment::Cell => ("surface at the air cell's centre", RGBColor(214, 39, 40)),
            Treatment::SubCell => (
                "surface inside its cell (ghost fluid)",
                RGBColor(31, 119, 180),
            ),
            Treatment::SubCellApic => ("ghost fluid and APIC", RGBColor(44, 160, 44)),
            Treatment::SubCellApicLoose => (
                "ghost fluid, APIC, separation below 0.95 diameters",
                RGBColor(148, 103, 189),
            ),
            Treatment::SubCellApicLooseMidpoint => {
                ("the same with midpoint moves", RGBColor(255, 127, 14))
            }
        }
    }
}

/// One resolution and treatment, measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AccuracyRow {
    /// Cells across the tank height.
    pub resolution: u32,
    /// Surface and transfer.
    pub treatment: Treatment,
    /// Slosh amplitude kept after about five periods, fraction: mean of [`kick_runs`] runs.
    pub slosh_kept: f32,
    /// Standard error of that mean, fraction.
    pub slosh_kept_se: f32,
    /// Period error against linear theory, fraction: mean of the same runs.
    pub period_error: f32,
    /// RMS change of the dam-break front over 1 s from the resolution half as fine, m, where
    /// that one was measured too (none at res 150 of 25, 50, 100, 150, 200): the fronts are the
    /// means of [`FRONT_RUNS`] jittered runs.
    pub front_change: Option<f32>,
    /// RMS distance of one run's front from that mean over 1 s, m: how far a single run's
    /// front is from the ensemble's, which a change smaller than this cannot be told from.
    pub front_spread: f32,
    /// RMS speed of still water, mean over 5–10 s, m/s.
    pub still_rms: f32,
}

/// `steps` fixed steps of `kind` at `resolution`; `slosh` replaces the file's tilt when given.
pub(super) fn history(
    kind: SceneKind,
    resolution: u32,
    settings: &FluidSettings,
    slosh: Option<SloshSettings>,
    steps: u64,
) -> Result<Vec<StepDiagnostics>, String> {
    history_from(kind, resolution, settings, slosh, steps, None)
}

/// [`history`] with every particle first moved by up to
/// [`JITTER`](crate::sim::scene::JITTER) of its radius in x and y, drawn from `seed`: one member
/// of an ensemble of runs that differ only in how the water's continuum was sampled.
pub(super) fn history_from(
    kind: SceneKind,
    resolution: u32,
    settings: &FluidSettings,
    slosh: Option<SloshSettings>,
    steps: u64,
    seed: Option<u64>,
) -> Result<Vec<StepDiagnostics>, String> {
    let mut app = headless_app(
        settings.clone(),
        SceneSettings::builtin(kind, Some(resolution)),
        SloshSettings::default(),
        1.0 / 60.0,
    )?;
    // Over what the scene file chose.
    app.insert_resource(settings.clone());
    if let Some(s) = slosh {
        app.insert_resource(s);
    }
    if let Some(seed) = seed {
        // The scene spawns in the first step's input stage: move the particles just after it.
        let mut seed = Some(seed);
        app.add_systems(
            FixedUpdate,
            (move |grid: Res<FluidGrid>, mut particles: Query<&mut Position>| {
                let Some(seed) = seed.take() else { return };
                let positions = particles.iter_mut().map(|p| &mut p.into_inner().0);
                jitter(positions, grid.0.particle_radius, seed);
            })
            .after(FluidSystems::ApplyInput)
            .before(FluidSystems::Prepare),
        );
    }
    Ok((0..steps)
        .map(|_| {
            app.world_mut().run_schedule(FixedMain);
            app.world().resource::<FluidDiagnostics>().last
        })
        .collect())
}

/// Amplitude kept (6.0–7.2 s against 0–1.2 s) and period (autocorrelation, 0.6–2 s) of `d(t)`.
pub fn slosh_figures(t: &[f64], d: &[f32]) -> (f32, f32) {
    let swing = |a: f64, b: f64| {
        let v: Vec<f32> = t
            .iter()
            .zip(d)
            .filter(|(t, _)| (a..=b).contains(*t))
            .map(|(_, d)| *d)
            .collect();
        v.iter().copied().fold(f32::MIN, f32::max) - v.iter().copied().fold(f32::MAX, f32::min)
    };
    let kept = swing(6.0, 7.2) / swing(0.0, 1.2).max(1e-9);
    let dt = if t.len() > 1 { t[1] - t[0] } else { 1.0 / 60.0 };
    let mean = d.iter().sum::<f32>() / d.len().max(1) as f32;
    let c: Vec<f32> = d.iter().map(|x| x - mean).collect();
    let lags = (0.6 / dt) as usize..(2.0 / dt) as usize;
    let best = lags
        .filter(|&lag| lag < c.len())
        .map(|lag| {
            let s: f32 = c.iter().zip(&c[lag..]).map(|(a, b)| a * b).sum();
            (lag, s)
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(lag, _)| lag);
    (kept, best as f32 * dt as f32)
}

fn rms_difference(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len()).max(1);
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f32>() / n as f32).sqrt()
}

/// The dam-break front over its first second at `resolution`, averaged over [`FRONT_RUNS`]
/// runs from jittered starts, and the runs' RMS distance from that mean (averaged over runs).
///
/// One run cannot show convergence: how the thin tongue happens to break up moves a single
/// run's front by a few centimetres, as much as a doubling of the grid does (session 8 saw
/// the 64 → 128 → 256 change ratio swing from 0.23 to 0.85 with the sub-step cap alone).
pub(super) fn dam_front_ensemble(
    resolution: u32,
    settings: &FluidSettings,
) -> Result<(Vec<f32>, f32), String> {
    let runs = (1..=FRONT_RUNS)
        .map(|seed| {
            history_from(
                SceneKind::DamBreak,
                resolution,
                settings,
                None,
                FRONT_STEPS,
                Some(seed),
            )
            .map(|h| h.iter().map(|d| d.front_x).collect::<Vec<f32>>())
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mean: Vec<f32> = (0..FRONT_STEPS as usize)
        .map(|i| runs.iter().map(|r| r[i]).sum::<f32>() / runs.len() as f32)
        .collect();
    let spread = runs.iter().map(|r| rms_difference(r, &mean)).sum::<f32>() / runs.len() as f32;
    Ok((mean, spread))
}

/// The slosh measure at `resolution`: the tank tilted 3° at once (switch mode, period 1000 s),
/// then left to slosh for 8 s; returns the amplitude kept ([`slosh_figures`]) and the period's
/// error against linear theory, as fractions. With `seed`, the particles start jittered (see
/// [`history_from`]).
pub(super) fn slosh_kick_from(
    resolution: u32,
    settings: &FluidSettings,
    seed: Option<u64>,
) -> Result<(f32, f32), String> {
    let tilt = SloshSettings {
        enabled: true,
        switch: true,
        period: 1000.0,
        tilt_degrees: 3.0,
    };
    let slosh = history_from(
        SceneKind::Slosh,
        resolution,
        settings,
        Some(tilt),
        480,
        seed,
    )?;
    let t: Vec<f64> = slosh.iter().map(|d| d.t).collect();
    let d: Vec<f32> = slosh
        .iter()
        .map(|d| d.surface_left - d.surface_right)
        .collect();
    let (kept, period) = slosh_figures(&t, &d);
    Ok((kept, period / resonant_period(1.0, 0.5, 9.81) - 1.0))
}

/// The slosh measure over an ensemble: the mean of the runs jittered by seeds `1..=runs`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KickEnsemble {
    /// Mean amplitude kept, fraction.
    pub kept: f32,
    /// Standard error of that mean (the runs' sample deviation over √runs), fraction.
    pub kept_se: f32,
    /// Mean period error against linear theory, fraction.
    pub period_error: f32,
}

/// [`slosh_kick_from`] for seeds `1..=runs`, averaged.
pub(super) fn slosh_kick_ensemble(
    resolution: u32,
    settings: &FluidSettings,
    runs: u64,
) -> Result<KickEnsemble, String> {
    let each = (1..=runs.max(1))
        .map(|seed| slosh_kick_from(resolution, settings, Some(seed)))
        .collect::<Result<Vec<_>, _>>()?;
    let n = each.len() as f32;
    let kept = each.iter().map(|r| r.0).sum::<f32>() / n;
    let period_error = each.iter().map(|r| r.1).sum::<f32>() / n;
    let var = each.iter().map(|r| (r.0 - kept).powi(2)).sum::<f32>() / (n - 1.0).max(1.0);
    Ok(KickEnsemble {
        kept,
        kept_se: (var / n).sqrt(),
        period_error,
    })
}

/// Still water's RMS speed at `resolution` with `settings`, mean over 5–10 s, m/s.
pub(super) fn still_rms(resolution: u32, settings: &FluidSettings) -> Result<f32, String> {
    resting_rms(SceneKind::Still, resolution, settings, None)
}

/// The RMS speed of `kind` at `resolution`, mean over 5–10 s and over [`STILL_RUNS`] runs
/// jittered by seeds `1..=STILL_RUNS` ([`history_from`]), m/s; `slosh` replaces the file's
/// tilt when given (as in [`history`]).
pub(super) fn resting_rms(
    kind: SceneKind,
    resolution: u32,
    settings: &FluidSettings,
    slosh: Option<SloshSettings>,
) -> Result<f32, String> {
    let mut sum = 0.0;
    for seed in 1..=STILL_RUNS {
        let h = history_from(
            kind,
            resolution,
            settings,
            slosh.clone(),
            STILL_STEPS as u64,
            Some(seed),
        )?;
        sum += super::points::mean(&h[STILL_STEPS / 2..], |d| d.rms_speed);
    }
    Ok(sum / STILL_RUNS as f32)
}

/// Measures every resolution with every treatment.
pub fn measure(
    resolutions: &[u32],
    mut progress: impl FnMut(&str),
) -> Result<Vec<AccuracyRow>, String> {
    let mut rows = Vec::new();
    for treatment in Treatment::ALL {
        let settings = treatment.settings();
        // Each resolution's mean front, for the change from the one half as fine.
        let mut fronts: Vec<(u32, Vec<f32>)> = Vec::new();
        for &res in resolutions {
            progress(&format!("accuracy res {res}, {treatment:?}"));
            let kick = slosh_kick_ensemble(res, &settings, kick_runs(res))?;
            let (dam, front_spread) = dam_front_ensemble(res, &settings)?;
            let front_change = fronts
                .iter()
                .find(|(r, _)| 2 * r == res)
                .map(|(_, c)| rms_difference(c, &dam));
            fronts.push((res, dam));
            rows.push(AccuracyRow {
                resolution: res,
                treatment,
                slosh_kept: kick.kept,
                slosh_kept_se: kick.kept_se,
                period_error: kick.period_error,
                front_change,
                front_spread,
                still_rms: still_rms(res, &settings)?,
            });
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests;
