//! The fixed step, not the frame rate, decides the physics.

mod common;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use common::*;
use flipbox::fluid::{FluidGrid, ObstacleBody};
use flipbox::pacing::{Pacing, PacingPlugin, PacingSettings};
use flipbox::prelude::*;
use flipbox::sim::Simulation;
use std::collections::BTreeMap;
use std::time::Duration;

#[test]
fn tank_gives_the_same_state_at_20_60_and_144_fps() {
    // The state after k fixed steps, recorded after every frame at each frame rate.
    let runs: Vec<BTreeMap<u64, u64>> = [20.0, 60.0, 144.0]
        .into_iter()
        .map(|fps| {
            let mut app = app(SceneKind::Tank, 40, fps);
            let mut states = BTreeMap::new();
            while steps(&app) < 75 {
                app.update();
                states.insert(steps(&app), hash(&mut app));
            }
            states
        })
        .collect();
    let common: Vec<u64> = runs[0]
        .keys()
        .filter(|k| runs[1].contains_key(k) && runs[2].contains_key(k))
        .copied()
        .collect();
    assert!(
        common.iter().any(|&k| k >= 60),
        "no common step count past 60: {common:?}"
    );
    for k in common {
        assert_eq!(
            runs[1][&k], runs[0][&k],
            "60 FPS differs from 20 FPS after {k} steps"
        );
        assert_eq!(
            runs[2][&k], runs[0][&k],
            "144 FPS differs from 20 FPS after {k} steps"
        );
    }
}

#[test]
fn ecs_pipeline_reproduces_the_core_bit_for_bit() {
    let mut app = app(SceneKind::DamBreak, 32, 60.0);
    run_steps(&mut app, 45, 1000);
    let mut sim = Simulation::new(builtin_scene(SceneKind::DamBreak, Some(32)));
    for _ in 0..45 {
        sim.step(1.0 / 60.0);
    }
    assert_eq!(hash(&mut app), sim.state_hash());
    assert_eq!(last(&app).front_x, sim.diagnostics.front_x);
}

#[test]
fn a_sub_stepped_step_reports_the_divergence_of_its_last_projection() {
    // The sandbox measures the divergence left behind only in a step's last sub-step (the
    // diagnostics read no other); the core measures every projection. A small CFL cap makes
    // the dam break sub-step, and both must report the same figures.
    let cfl = 0.5;
    let mut app = app_with(SceneKind::DamBreak, 32, 60.0, |app| {
        app.insert_resource(FluidSettings {
            max_cfl: cfl,
            ..FluidSettings::default()
        });
    });
    run_steps(&mut app, 30, 1000);
    let mut sim = Simulation::new(builtin_scene(SceneKind::DamBreak, Some(32)));
    sim.params.max_cfl = cfl;
    for _ in 0..30 {
        sim.step(1.0 / 60.0);
    }
    let (ecs, core) = (last(&app), sim.diagnostics);
    assert!(
        ecs.substeps > 1,
        "{} sub-steps: the test needs several",
        ecs.substeps
    );
    assert_eq!(hash(&mut app), sim.state_hash());
    assert!(
        ecs.div_rms > 0.0 && ecs.div_max > 0.0,
        "{} {}",
        ecs.div_rms,
        ecs.div_max
    );
    assert_eq!((ecs.div_rms, ecs.div_max), (core.div_rms, core.div_max));
}

#[test]
fn five_fps_catches_up_and_one_second_frames_slow_down_gracefully() {
    let mut app = app(SceneKind::Tank, 40, 5.0);
    for frame in 1..=10u64 {
        app.update();
        // 200 ms frames: 12 fixed steps each (1/60 s is not exact in nanoseconds, so the
        // accumulator may carry one to the next frame); simulated time keeps up with real time.
        let n = steps(&app);
        assert!(
            n + 1 >= 12 * frame && n <= 12 * frame,
            "{n} steps after {frame} frames"
        );
    }
    // One-second frames exceed the virtual clock's cap (250 ms): at most 15 steps a frame, so a
    // slow machine slows the simulation down instead of spiralling.
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs(1)));
    for _ in 0..5 {
        let before = steps(&app);
        app.update();
        let ran = steps(&app) - before;
        assert!((1..=15).contains(&ran), "{ran} steps in one frame");
        let d = last(&app);
        assert!(!d.has_nan() && d.leaks == 0 && d.max_speed < 20.0, "{d:?}");
    }
    let world = app.world_mut();
    let o = world.query::<&ObstacleBody>().single(world).unwrap().0;
    let tank = world.resource::<FluidGrid>().0.tank;
    assert!(o.position.is_finite() && tank.contains(o.position));
}

/// A headless app with frame pacing, protecting `min_fps`.
fn paced_app(scene: SceneKind, resolution: u32, fps: f64, min_fps: f32) -> App {
    app_with(scene, resolution, fps, |app| {
        app.add_plugins(PacingPlugin)
            .insert_resource(PacingSettings {
                enabled: true,
                min_fps,
            });
    })
}

#[test]
fn pacing_runs_one_step_a_frame_when_a_step_exceeds_the_frame_budget() {
    // 240 FPS leaves about 4 ms a frame; a 25,752-particle step costs more than that on any
    // machine this runs on, so one-second frames get one step each instead of Bevy's 15: slow
    // motion, not a frozen window. (Up to 3, plus one carried over, where tests running beside
    // this one stretch the rest of the frame.)
    let mut app = paced_app(SceneKind::Tank, 100, 1.0, 240.0);
    app.update();
    app.update();
    for _ in 0..4 {
        let before = steps(&app);
        app.update();
        let ran = steps(&app) - before;
        assert!((1..=4).contains(&ran), "{ran} steps in one frame");
    }
    let pacing = *app.world().resource::<Pacing>();
    assert!(pacing.limiting && pacing.max_steps <= 3, "{pacing:?}");
    // One step a second: the panel reads slow motion.
    assert!(pacing.sim_speed < 0.5, "{pacing:?}");
    assert!(pacing.step_ms > 0.0, "{pacing:?}");
    let d = last(&app);
    assert!(!d.has_nan() && d.leaks == 0, "{d:?}");
}

#[test]
fn pacing_with_room_in_the_budget_keeps_real_time() {
    // 200 ms frames, with a budget of a whole second (so that other tests running beside this
    // one cannot squeeze it): 12 steps each, as without pacing.
    let mut app = paced_app(SceneKind::Tank, 24, 5.0, 1.0);
    let start = steps(&app);
    for frame in 1..=6u64 {
        app.update();
        let n = steps(&app) - start;
        assert!(
            n + 1 >= 12 * frame && n <= 12 * frame,
            "{n} steps after {frame} frames"
        );
    }
    let speed = app.world().resource::<Pacing>().sim_speed;
    assert!(speed > 0.95, "real time, but sim speed {speed}");
    // One-second frames get Bevy's full 15.
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs(1)));
    for _ in 0..3 {
        let before = steps(&app);
        app.update();
        let ran = steps(&app) - before;
        assert!((14..=16).contains(&ran), "{ran} steps in one frame");
    }
    let pacing = *app.world().resource::<Pacing>();
    assert!(!pacing.limiting, "{pacing:?}");
}
