//! The points of `flipbox bench`'s speed/accuracy chart and how each is measured: the settings
//! of a point, what it forces on every scene, and the runs through
//! [`FluidPlugin`](crate::fluid::FluidPlugin) (the sandbox's own systems) that give its speed
//! on the tank and its accuracy on the other scenes.

use super::charts::pareto;
use super::run::builtin_app;
use crate::fluid::{FluidDiagnostics, FluidSettings, Particle, Position};
use crate::sim::{SceneKind, StageTimes, StepDiagnostics};
use bevy::app::FixedMain;
use bevy::prelude::{Entity, With};
use std::fmt::Write as _;

/// One point of the speed/accuracy chart.
#[derive(Clone, Debug)]
pub(super) struct Config {
    pub(super) label: String,
    pub(super) group: &'static str,
    pub(super) settings: FluidSettings,
    pub(super) resolution: u32,
    pub(super) is_default: bool,
    /// What every scene runs with over its file's choices.
    pub(super) forced: Forced,
}

/// Settings a chart point forces on every scene over what each scene file chooses; `None`
/// keeps the files' choices.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Forced {
    /// Where the free surface goes (`Some(true)`: inside its cell).
    pub(super) surface: Option<bool>,
    /// How particles move (`Some(true)`: the midpoint rule).
    pub(super) midpoint: Option<bool>,
    /// Whether obstacles cut faces (`Some(true)`: fractional face weights).
    pub(super) cut_faces: Option<bool>,
}

#[derive(Clone, Debug, Default)]
pub(super) struct Measured {
    pub(super) particles: usize,
    pub(super) ms_per_step: f32,
    pub(super) div_rms: f32,
    pub(super) volume_drift: f32,
    /// Still water's RMS speed, mean over the second half of its run (5–10 s; 1–2 s quick).
    pub(super) still_rms: f32,
    pub(super) front: f32,
    pub(super) front_error: f32,
}

pub(super) struct Sizes {
    pub(super) warmup: u64,
    pub(super) timed: u64,
    pub(super) slosh_seconds: f64,
    pub(super) still_seconds: f64,
}

/// `speed_accuracy.csv`: one row per point, with whether it is the default and on the
/// divergence Pareto front.
pub(super) fn speed_accuracy_csv(configs: &[Config], measured: &[Measured]) -> String {
    let mut csv = String::from(
        "label,group,resolution,particles,ms_per_step,particle_steps_per_s,div_rms,volume_drift,still_rms,front_x,front_error,default,pareto_div\n",
    );
    let div_points: Vec<(f32, f32)> = measured
        .iter()
        .map(|m| (m.ms_per_step, m.div_rms))
        .collect();
    let front = pareto(&div_points);
    for (k, (c, m)) in configs.iter().zip(measured).enumerate() {
        let _ = writeln!(
            csv,
            "{},{},{},{},{:.4},{:.0},{:.4e},{:.4e},{:.4e},{:.4},{:.4},{},{}",
            c.label,
            c.group,
            c.resolution,
            m.particles,
            m.ms_per_step,
            m.particles as f32 * 1000.0 / m.ms_per_step.max(1e-6),
            m.div_rms,
            m.volume_drift,
            m.still_rms,
            m.front,
            m.front_error,
            c.is_default,
            front.contains(&k)
        );
    }
    csv
}

/// Runs `steps` fixed steps of `scene` and returns every step's diagnostics.
pub(super) fn run_scene(
    settings: &FluidSettings,
    scene: SceneKind,
    resolution: u32,
    steps: u64,
    keep_below: Option<f32>,
) -> Vec<StepDiagnostics> {
    run_scene_with(
        settings,
        scene,
        resolution,
        steps,
        keep_below,
        Forced::default(),
    )
}

/// [`run_scene`], with the free surface, the particles' moves and the obstacles' faces forced
/// as `forced` says.
fn run_scene_with(
    settings: &FluidSettings,
    scene: SceneKind,
    resolution: u32,
    steps: u64,
    keep_below: Option<f32>,
    forced: Forced,
) -> Vec<StepDiagnostics> {
    let mut app = builtin_app(settings.clone(), scene, resolution);
    // The point's transfer, not the scene file's.
    app.world_mut().resource_mut::<FluidSettings>().apic = settings.apic;
    if let Some(sub_cell) = forced.surface {
        app.world_mut()
            .resource_mut::<FluidSettings>()
            .sub_cell_surface = sub_cell;
    }
    if let Some(midpoint) = forced.midpoint {
        app.world_mut()
            .resource_mut::<FluidSettings>()
            .midpoint_advection = midpoint;
    }
    if let Some(cut) = forced.cut_faces {
        app.world_mut()
            .resource_mut::<FluidSettings>()
            .cut_solid_faces = cut;
    }
    app.world_mut().run_schedule(FixedMain);
    if let Some(fraction) = keep_below {
        // Thin the water block to vary the particle count on a fixed grid.
        let world = app.world_mut();
        let top = world
            .query_filtered::<&Position, With<Particle>>()
            .iter(world)
            .map(|p| p.0.y)
            .fold(0.0f32, f32::max);
        let cut = top * fraction;
        let doomed: Vec<Entity> = world
            .query_filtered::<(Entity, &Position), With<Particle>>()
            .iter(world)
            .filter(|(_, p)| p.0.y > cut)
            .map(|(e, _)| e)
            .collect();
        for e in doomed {
            world.despawn(e);
        }
    }
    (0..steps)
        .map(|_| {
            app.world_mut().run_schedule(FixedMain);
            app.world().resource::<FluidDiagnostics>().last
        })
        .collect()
}

/// Median of `f` over the steps of `history` (0 for none; the upper one of an even count, as
/// the scaling chart and the README's tables take it): what a step takes, a stall of the
/// machine aside.
pub(super) fn median(history: &[StepDiagnostics], f: impl Fn(&StepDiagnostics) -> f32) -> f32 {
    upper_median(history.iter().map(f).collect()).unwrap_or(0.0)
}

/// The middle of `v` once sorted, the upper one of an even count (`None` when empty).
pub(super) fn upper_median(mut v: Vec<f32>) -> Option<f32> {
    v.sort_by(f32::total_cmp);
    v.get(v.len() / 2).copied()
}

/// The median of each point's timing rounds, in place of its first timing.
///
/// On this project's VM a run's speed moves by up to a third from one minute to the next (its
/// host's load comes and goes), far more than within one 180-step run. So each point's tank is
/// timed again in [`TIMING_ROUNDS`] rounds that go through all the points in turn, and a point
/// takes the median of its rounds: every point then samples the same spells.
pub(super) fn median_of_rounds(first: &mut [Measured], rounds: &[Vec<f32>]) {
    for (k, m) in first.iter_mut().enumerate() {
        let runs = std::iter::once(m.ms_per_step).chain(rounds.iter().map(|r| r[k]));
        m.ms_per_step = upper_median(runs.collect()).unwrap_or(m.ms_per_step);
    }
}

/// Timing rounds of the speed/accuracy chart beyond each point's first run (none with
/// `--quick`): three runs a point in all.
pub(super) const TIMING_ROUNDS: usize = 2;

/// Mean of `f` over the steps of `history` (0 for none).
pub(super) fn mean(history: &[StepDiagnostics], f: impl Fn(&StepDiagnostics) -> f32) -> f32 {
    history.iter().map(f).sum::<f32>() / history.len().max(1) as f32
}

pub(super) fn mean_stages(history: &[StepDiagnostics]) -> StageTimes {
    let n = history.len().max(1) as f32;
    let mut s = StageTimes::default();
    for d in history {
        let t = d.stages;
        s.integrate += t.integrate / n;
        s.sort += t.sort / n;
        s.separate += t.separate / n;
        s.collide += t.collide / n;
        s.to_grid += t.to_grid / n;
        s.density += t.density / n;
        s.project += t.project / n;
        s.to_particles += t.to_particles / n;
        s.diagnose += t.diagnose / n;
    }
    s
}

/// The timed steps of one tank run of `c`, after its warm-up.
pub(super) fn timed_tank(c: &Config, sizes: &Sizes) -> Vec<StepDiagnostics> {
    let mut tank = run_scene_with(
        &c.settings,
        SceneKind::Tank,
        c.resolution,
        sizes.warmup + sizes.timed,
        None,
        c.forced,
    );
    tank.drain(..(sizes.warmup as usize).min(tank.len()));
    tank
}

pub(super) fn measure(c: &Config, sizes: &Sizes, reference_front: f32) -> Measured {
    let timed = &timed_tank(c, sizes)[..];
    let small = (c.resolution / 2).max(16);
    let slosh = run_scene_with(
        &c.settings,
        SceneKind::Slosh,
        small,
        (sizes.slosh_seconds * 60.0) as u64,
        None,
        c.forced,
    );
    let v0 = slosh.first().map(|d| d.volume_ratio).unwrap_or(1.0);
    let still = run_scene_with(
        &c.settings,
        SceneKind::Still,
        small,
        (sizes.still_seconds * 60.0) as u64,
        None,
        c.forced,
    );
    let dam = run_scene_with(
        &c.settings,
        SceneKind::DamBreak,
        (c.resolution * 64 / 100).max(16),
        30,
        None,
        c.forced,
    );
    let front = dam.last().map(|d| d.front_x).unwrap_or(0.0);
    Measured {
        particles: timed.last().map(|d| d.particles).unwrap_or(0),
        ms_per_step: median(timed, |d| d.step_ms),
        div_rms: mean(timed, |d| d.div_rms),
        volume_drift: slosh
            .iter()
            .map(|d| (d.volume_ratio / v0 - 1.0).abs())
            .fold(0.0, f32::max),
        // The mean over the run's second half, as the accuracy chart and `figures.csv` take it:
        // one step's value swings by two orders of magnitude from the next.
        still_rms: mean(&still[still.len() / 2..], |d| d.rms_speed),
        front,
        front_error: (front - reference_front).abs(),
    }
}

pub(super) fn configs(quick: bool) -> Vec<Config> {
    let d = FluidSettings::default();
    let mut out = vec![Config {
        label: "pcg 1e-2 (default)".into(),
        group: "solver",
        settings: d.clone(),
        resolution: 100,
        is_default: true,
        forced: Forced::default(),
    }];
    let sor: &[u32] = if quick {
        &[20, 50]
    } else {
        &[10, 20, 50, 100, 200]
    };
    for &n in sor {
        out.push(Config {
            label: format!("sor {n}"),
            group: "solver",
            settings: FluidSettings {
                use_sor: true,
                sor_iterations: n,
                ..d.clone()
            },
            resolution: 100,
            is_default: false,
            forced: Forced::default(),
        });
    }
    let tols: &[f32] = if quick { &[1e-3] } else { &[1e-3, 1e-4, 1e-5] };
    for &t in tols {
        out.push(Config {
            label: format!("pcg {t:.0e}"),
            group: "solver",
            settings: FluidSettings {
                tolerance: t,
                ..d.clone()
            },
            resolution: 100,
            is_default: false,
            forced: Forced::default(),
        });
    }
    if !quick {
        for (label, s) in [
            (
                "PIC",
                FluidSettings {
                    flip_ratio: 0.0,
                    ..d.clone()
                },
            ),
            (
                "FLIP 0.95",
                FluidSettings {
                    flip_ratio: 0.95,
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
        ] {
            out.push(Config {
                label: label.into(),
                group: "transfer",
                settings: s,
                resolution: 100,
                is_default: false,
                forced: Forced::default(),
            });
        }
        for (label, cfl) in [("max CFL 1", 1.0), ("max CFL 2", 2.0)] {
            out.push(Config {
                label: label.into(),
                group: "substeps",
                settings: FluidSettings {
                    max_cfl: cfl,
                    ..d.clone()
                },
                resolution: 100,
                is_default: false,
                forced: Forced::default(),
            });
        }
    }
    if !quick {
        // The free-surface boundary (issue #11) on every scene, over the scene files' choices.
        for (label, sub_cell) in [("cell surface", false), ("sub-cell surface", true)] {
            out.push(Config {
                label: label.into(),
                group: "boundary",
                settings: d.clone(),
                resolution: 100,
                is_default: false,
                forced: Forced {
                    surface: Some(sub_cell),
                    ..Forced::default()
                },
            });
        }
        // The solid boundary (Batty et al. 2007): only the tank has an obstacle, so the point
        // moves the speed and the tank's divergence alone.
        out.push(Config {
            label: "obstacles cut faces".into(),
            group: "boundary",
            settings: d.clone(),
            resolution: 100,
            is_default: false,
            forced: Forced {
                cut_faces: Some(true),
                ..Forced::default()
            },
        });
    }
    // How particles move, on every scene over the files' choices (the tank's is the midpoint
    // rule, the others' Euler).
    for (label, midpoint) in [("Euler moves", false), ("midpoint moves", true)] {
        out.push(Config {
            label: label.into(),
            group: "advection",
            settings: d.clone(),
            resolution: 100,
            is_default: false,
            forced: Forced {
                midpoint: Some(midpoint),
                ..Forced::default()
            },
        });
    }
    let resolutions: &[u32] = if quick { &[50] } else { &[50, 200] };
    for &r in resolutions {
        out.push(Config {
            label: format!("res {r}"),
            group: "resolution",
            settings: d.clone(),
            resolution: r,
            is_default: false,
            forced: Forced::default(),
        });
    }
    out
}

#[cfg(test)]
mod tests;
