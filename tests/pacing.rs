//! Frame pacing against steps of known cost: a fixed step that sleeps, so that what pacing
//! measures is the same on any machine. These tests live apart from the fluid's, whose steps
//! running beside them would stretch the frames they measure, and take turns: the apps share
//! Bevy's task pools, where one app's sleeping step holds a thread that another app's step
//! waits for.

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use flipbox::fluid::SimClock;
use flipbox::pacing::{MAX_DEBT, Pacing, PacingPlugin, PacingSettings, steps_in_budget};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::Duration;

/// Held by each test while it runs, so that they run one at a time.
static TURN: Mutex<()> = Mutex::new(());

fn my_turn() -> MutexGuard<'static, ()> {
    TURN.lock().unwrap_or_else(PoisonError::into_inner)
}

/// An app whose fixed step costs `ms` of wall time and does nothing else, paced to protect
/// `min_fps`.
fn app_with_steps_of(ms: u64, min_fps: f32) -> App {
    let mut app = App::new();
    app.add_plugins(MinimalPlugins)
        .add_plugins(PacingPlugin)
        .insert_resource(PacingSettings {
            enabled: true,
            min_fps,
        })
        .init_resource::<SimClock>()
        .insert_resource(Time::<Fixed>::from_hz(60.0))
        .add_systems(FixedUpdate, move |mut clock: ResMut<SimClock>| {
            std::thread::sleep(Duration::from_millis(ms));
            clock.steps += 1;
        });
    app
}

/// 10 ms steps at 100 FPS, which leaves 10 ms: one step a frame (two where tests beside this
/// one stretch the rest of the frame, which physics may then match), after eight frames of
/// 16 ms to measure the costs.
fn one_step_a_frame() -> App {
    let mut app = app_with_steps_of(10, 100.0);
    for _ in 0..8 {
        frame(&mut app, 16);
    }
    app
}

/// Runs one frame of `ms` real milliseconds; returns the fixed steps it ran, checked against
/// the cap pacing set for it.
fn frame(app: &mut App, ms: u64) -> u64 {
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(
        ms,
    )));
    let cap = app.world().resource::<Pacing>().max_steps as u64;
    let before = app.world().resource::<SimClock>().steps;
    app.update();
    let ran = app.world().resource::<SimClock>().steps - before;
    assert!(ran <= cap, "{ran} steps in a frame capped at {cap}");
    ran
}

#[test]
fn a_frame_spike_that_pacing_caps_is_run_on_the_frames_after_it() {
    let _turn = my_turn();
    let mut app = one_step_a_frame();
    let dt = Duration::from_secs_f64(1.0 / 60.0);
    let cap = app.world().resource::<Pacing>().max_steps;
    let overstep = app.world().resource::<Time<Fixed>>().overstep();
    // The time the spike's frame may run: its cap's steps and less than one more.
    let room = dt * (cap + 1) - Duration::from_micros(1);
    let before = app.world().resource::<SimClock>().steps;
    let lost_before = app.world().resource::<Pacing>().lost;
    // A 400 ms spike: the cap's steps run, the clock drops about 367 ms, 250 ms of it is kept
    // as debt and the rest is reported lost.
    assert_eq!(frame(&mut app, 400), cap as u64);
    let pacing = *app.world().resource::<Pacing>();
    assert_eq!(pacing.debt, MAX_DEBT);
    let lost = pacing.lost - lost_before;
    let dropped = Duration::from_millis(400) - (room - overstep);
    assert!(
        lost.abs_diff(dropped - MAX_DEBT) < Duration::from_micros(10),
        "lost {lost:?}, dropped {dropped:?}"
    );
    // Thirty 1 ms frames, each with room for a step: the debt runs at most each frame's cap,
    // and is gone before they end.
    for _ in 0..30 {
        frame(&mut app, 1);
    }
    assert_eq!(app.world().resource::<Pacing>().debt, Duration::ZERO);
    // All the time but what the cap dropped beyond the debt was run: the spike's room, the
    // debt and the 30 ms of short frames.
    let kept = room + MAX_DEBT + Duration::from_millis(30);
    let expected = (kept.as_secs_f64() / dt.as_secs_f64()).floor() as u64;
    let ran = app.world().resource::<SimClock>().steps - before;
    assert!(
        ran + 1 >= expected && ran <= expected,
        "{ran} steps, expected {expected} (without the debt: 3 or 4)"
    );
}

#[test]
fn sustained_slow_motion_owes_no_more_than_the_debt_cap() {
    let _turn = my_turn();
    let mut app = one_step_a_frame();
    // Ten one-second frames: slow motion, the debt stays at its cap.
    for _ in 0..10 {
        assert!(frame(&mut app, 1000) >= 1);
    }
    assert_eq!(app.world().resource::<Pacing>().debt, MAX_DEBT);
    // Then cheap frames of 1 ms: what is run beyond their own time is the cap's 15 steps, not
    // the ten seconds that went by.
    let before = app.world().resource::<SimClock>().steps;
    let overstep = app.world().resource::<Time<Fixed>>().overstep();
    for _ in 0..40 {
        frame(&mut app, 1);
    }
    let ran = app.world().resource::<SimClock>().steps - before;
    let dt = 1.0 / 60.0;
    let most = ((overstep.as_secs_f64() + MAX_DEBT.as_secs_f64() + 0.040) / dt).floor() as u64;
    assert!(
        ran <= most && ran + 1 >= most,
        "{ran} steps, at most {most}"
    );
}

#[test]
fn a_budget_of_two_steps_less_a_little_runs_two_a_frame_not_one() {
    let _turn = my_turn();
    // 25 FPS leaves 40 ms, just under two 20 ms steps (each a little over 20 ms). Whole steps
    // alone would run one a frame; the carried fraction runs two nearly every frame, the frame
    // a few percent past its budget. One-second frames keep physics behind.
    let mut app = app_with_steps_of(20, 25.0);
    for _ in 0..4 {
        frame(&mut app, 1000);
    }
    let mut total = 0;
    for i in 0..20 {
        let p = *app.world().resource::<Pacing>();
        let budget = steps_in_budget(p.step_ms, p.other_ms, 25.0);
        let ran = frame(&mut app, 1000);
        // Never more than a tenth past the budget.
        assert!(
            ran >= 1 && ran as f32 <= (budget * 1.1).floor().max(1.0),
            "frame {i} ran {ran} steps on a budget of {budget}"
        );
        total += ran;
    }
    // 20 with whole steps alone; about 40 with the fraction carried (two a frame while the
    // budget holds at least 1.82 steps: steps stretched to 21.9 ms by tests running beside
    // this one, or 3.4 ms of the frame taken by the rest).
    assert!((35..=40).contains(&total), "{total} steps in 20 frames");
}
