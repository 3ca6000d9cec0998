//! Tests of the accuracy chart's measures: the slosh ensemble, still water, the jittered dam break, the decay reader.

use super::*;
use crate::sim::{Advection, Transfer};

#[test]
fn the_slosh_scene_at_its_own_settings_keeps_four_fifths_of_its_wave_over_an_ensemble() {
    // Issue #11's stretch goal at the scene's default, and its goal at res 100, is 80% of
    // the first period's swing left after five periods, the period within 2% of linear
    // theory (the chart publishes 88 ± 1% for these settings).
    let settings = slosh_scene_settings();
    assert_eq!(settings, Treatment::SubCellApicLoose.settings());
    // The ensemble the accuracy chart publishes, not one run that may be lucky.
    let runs = kick_runs(SLOSH_RES);
    let kick = slosh_kick_ensemble(SLOSH_RES, &settings, runs).expect("runs");
    assert!(kick.kept >= 0.8, "kept {:.0}%", 100.0 * kick.kept);
    assert!(
        kick.period_error.abs() <= 0.02,
        "period error {}",
        kick.period_error
    );
}

/// The `slosh` scene file's resolution.
const SLOSH_RES: u32 = 100;

/// The settings the `slosh` scene file loads, checked to be at [`SLOSH_RES`].
fn slosh_scene_settings() -> FluidSettings {
    let spec = crate::scene_file::builtin_spec(SceneKind::Slosh).expect("slosh loads");
    assert_eq!(spec.resolution, SLOSH_RES);
    FluidSettings {
        sub_cell_surface: spec.sub_cell_surface,
        apic: spec.transfer == Transfer::Apic,
        separation_distance: spec.separation_distance,
        midpoint_advection: spec.advection == Advection::Midpoint,
        ..FluidSettings::default()
    }
}

#[test]
fn still_water_at_the_slosh_scenes_settings_stays_under_half_a_millimetre_a_second() {
    // Issue #11: still water as still as before the sub-cell surface, at most 5e-4 m/s, in
    // the `still` tank and in the slosh scene's own with its tilt off, as the mean of runs
    // from jittered starts (from its lattice, water at separation 0.9 read 4.7e-4 here but
    // 6.8e-4 from jittered starts, with bursts to 1.7e-3; at 0.95, 3.6e-4 and at most
    // 4.1e-4). While the sub-cell surface took the rest density for full water, the
    // columns by the walls (whose splat reads low) put it half a cell low and shook: 1.0e-3
    // and 2.2e-3 m/s here.
    let settings = slosh_scene_settings();
    let still = still_rms(SLOSH_RES, &settings).expect("runs");
    assert!(still <= 5e-4, "RMS {still:.2e} m/s at the scene's settings");
    let resting = SloshSettings {
        enabled: false,
        ..SloshSettings::default()
    };
    let own = resting_rms(SceneKind::Slosh, SLOSH_RES, &settings, Some(resting)).expect("runs");
    assert!(own <= 5e-4, "RMS {own:.2e} m/s in the slosh tank at rest");
    // The same measure must see moving water: the scene's own sloshing reads far above.
    let sloshing = SloshSettings {
        enabled: true,
        ..SloshSettings::default()
    };
    let moving = resting_rms(SceneKind::Slosh, SLOSH_RES, &settings, Some(sloshing)).expect("runs");
    assert!(moving > 100.0 * 5e-4, "RMS {moving:.2e} m/s while sloshing");
}

#[test]
fn a_jittered_dam_break_repeats_its_seed_and_differs_from_the_lattice() {
    // The ensemble is only an ensemble if the jitter moves the particles, and only
    // reproducible if a seed gives the same run twice.
    let s = Treatment::Cell.settings();
    let front = |seed| -> Vec<f32> {
        history_from(SceneKind::DamBreak, 32, &s, None, 30, seed)
            .expect("runs")
            .iter()
            .map(|d| d.front_x)
            .collect()
    };
    let (lattice, one, again, two) = (front(None), front(Some(1)), front(Some(1)), front(Some(2)));
    assert_eq!(one, again);
    assert_ne!(one, lattice);
    assert_ne!(one, two);
    // Jitter of a quarter radius is a sampling change, not a different flow: the fronts
    // stay within a few cells of each other.
    assert!(
        rms_difference(&one, &lattice) < 0.2,
        "{}",
        rms_difference(&one, &lattice)
    );
    let (mean, spread) = dam_front_ensemble(32, &s).expect("runs");
    assert_eq!(mean.len(), FRONT_STEPS as usize);
    assert!(spread > 0.0 && spread < 0.2, "{spread}");
}

#[test]
fn a_damped_cosine_reads_its_decay_and_period() {
    // Period 1.2 s, amplitude halving every 3 s: after 6 s a quarter is left.
    let t: Vec<f64> = (0..480).map(|k| k as f64 / 60.0).collect();
    let d: Vec<f32> = t
        .iter()
        .map(|&t| (0.5f64.powf(t / 3.0) * (2.0 * std::f64::consts::PI * t / 1.2).cos()) as f32)
        .collect();
    let (kept, period) = slosh_figures(&t, &d);
    assert!((kept - 0.25).abs() < 0.03, "{kept}");
    assert!((period - 1.2).abs() < 1.0 / 60.0, "{period}");
}
