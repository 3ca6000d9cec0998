//! Frame pacing: how many fixed steps one frame may run to catch up.
//!
//! Physics runs at a fixed rate, so after a slow frame the fixed loop runs several steps to catch
//! up. When one step costs more wall time than it simulates (106,908 particles take about 55 ms
//! for a 16.7 ms step), catching up never succeeds: Bevy runs its maximum of 15 steps (the
//! 250 ms cap of `Time<Virtual>`) every frame, and the window shows about one frame a second.
//!
//! Pacing caps the steps per frame instead, from measured costs: physics may take what keeps the
//! frame rate at [`PacingSettings::min_fps`], but never less than one step and never less time
//! than the rest of the frame takes. Under a cheap scene it changes nothing; under a heavy one
//! the water moves in slow motion while the window stays responsive (106,908 particles on the
//! H100 machine: 12.8 FPS at 12.8 steps/s, against 1.1 FPS at 17.2 steps/s unpaced); and when
//! drawing itself is slow (lavapipe) physics still gets half of each frame, which keeps 25,752
//! particles near real time (49 steps/s at 4.7 FPS; with the debt and carried fraction below,
//! the panel read 60 steps/s at 4 FPS on the 2-core VM, 2026-12-22). Only how much simulated
//! time passes per frame changes: every step stays the same fixed step, so results do not
//! depend on pacing.
//!
//! A cap drops the time a long frame brings beyond its allowed steps. When the long frame was a
//! spike (one step that needed many sub-steps) and the frames after it have room, that time is
//! owed, not lost: pacing keeps it as a debt of at most [`MAX_DEBT`] and adds it back to the fixed
//! clock on later frames, as much as each frame's cap leaves room for. Sustained slow motion only
//! fills the debt to its cap; the cap keeps it from fast-forwarding the water once the load drops.

use crate::fluid::SimClock;
use bevy::prelude::*;
use std::time::{Duration, Instant};

/// Bevy's own catch-up cap: 250 ms of virtual time, 15 steps at 60 Hz.
const BEVY_MAX_DELTA: Duration = Duration::from_millis(250);

/// Most dropped time kept to be run later: Bevy's own catch-up cap, 15 steps at 60 Hz. At res
/// 200 on the 16-core device a cap of 100 ms still lost 0.15–0.22 s in 11.5 s of frames (59.5–59.8
/// fixed steps a second) where spikes came close together.
pub const MAX_DEBT: Duration = BEVY_MAX_DELTA;

/// Measures step and frame costs and sets `Time<Virtual>`'s maximum delta each frame. Works
/// under `MinimalPlugins`.
pub struct PacingPlugin;

impl Plugin for PacingPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PacingSettings>()
            .init_resource::<Pacing>()
            .add_systems(
                RunFixedMainLoop,
                (
                    start_fixed_loop.in_set(RunFixedMainLoopSystems::BeforeFixedMainLoop),
                    finish_fixed_loop.in_set(RunFixedMainLoopSystems::AfterFixedMainLoop),
                ),
            );
    }
}

/// How the fixed loop may catch up (the panel edits it).
#[derive(Resource, Reflect, Clone, Debug, PartialEq)]
#[reflect(Resource)]
pub struct PacingSettings {
    /// Cap the steps per frame from measured costs; off leaves Bevy's 250 ms cap. Default: on.
    pub enabled: bool,
    /// Frame rate protected while physics is behind, frames/s; clamped to [1, 240].
    /// Default: `30`.
    pub min_fps: f32,
}

impl Default for PacingSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            min_fps: 30.0,
        }
    }
}

/// What pacing measured, and the cap it set.
#[derive(Resource, Clone, Copy, Debug)]
pub struct Pacing {
    /// Wall time of one fixed step, smoothed, ms.
    pub step_ms: f32,
    /// Wall time of a frame beyond its fixed steps (drawing, UI, input), smoothed, ms.
    pub other_ms: f32,
    /// Fixed steps the next frame may run.
    pub max_steps: u32,
    /// The fractional steps behind `max_steps`: the budget's and what the last frame left.
    allowed: f32,
    /// Whether the cap is below Bevy's, i.e. the simulation may run slower than real time.
    pub limiting: bool,
    /// Simulated time per real second, smoothed: below 1 the water runs in slow motion
    /// (whether pacing or Bevy's own cap dropped the time).
    pub sim_speed: f32,
    /// Virtual time the cap dropped and later frames have not yet run, at most [`MAX_DEBT`].
    pub debt: Duration,
    /// Virtual time dropped for good since the app started: beyond the debt's cap, or by
    /// Bevy's own cap while pacing does not limit.
    pub lost: Duration,
    /// Debt this frame repaid to the fixed clock.
    repaid: Duration,
    /// Start of this frame's fixed loop and the step count then.
    started: Option<(Instant, u64)>,
    /// Start of the previous frame's fixed loop and the wall time its steps took, ms.
    previous: Option<(Instant, f32)>,
}

impl Default for Pacing {
    fn default() -> Self {
        Self {
            step_ms: 0.0,
            other_ms: 0.0,
            max_steps: 15,
            allowed: 15.0,
            limiting: false,
            sim_speed: 1.0,
            debt: Duration::ZERO,
            lost: Duration::ZERO,
            repaid: Duration::ZERO,
            started: None,
            previous: None,
        }
    }
}

/// Fixed steps, fractional, that fill the frame budget of `min_fps` beside the rest of the frame
/// (`other_ms`), physics getting at least as much time as the rest of the frame.
pub fn steps_in_budget(step_ms: f32, other_ms: f32, min_fps: f32) -> f32 {
    let min_fps = if min_fps.is_nan() {
        30.0
    } else {
        min_fps.clamp(1.0, 240.0)
    };
    let other_ms = other_ms.max(0.0);
    let budget = (1000.0 / min_fps - other_ms).max(other_ms);
    budget / step_ms.max(1e-3)
}

/// `steps` rounded down, at least one, at most `limit` (NaN: `limit`).
fn whole_steps(steps: f32, limit: u32) -> u32 {
    let steps = if steps.is_nan() { f32::MAX } else { steps };
    (steps.floor().min(limit as f32) as u32).clamp(1, limit.max(1))
}

/// How far past its budget the carried fraction of a step may take a frame: 10%.
pub const OVERRUN: f32 = 0.1;

/// The steps the next frame may run, and the allowance they come from, when each frame's budget
/// holds `budget_steps` (fractional) and the last frame, allowed `allowed` steps' worth, ran
/// `ran`.
///
/// Whole steps alone waste the fraction: a budget of 1.94 steps (15.5 ms steps in 30 ms) ran one
/// step a frame, and 18.5 ms frames that bring 16.7 ms of steps at most fell behind for good
/// (54 FPS, 57 steps a second on the device at res 200). The unused fraction is carried instead,
/// so those frames run one or two steps, 1.94 on average. A frame may go past its budget by at
/// most [`OVERRUN`] that way: a budget of 1.4 steps still runs one a frame, since two would make
/// a frame 43% longer than the budget allows (at res 300 that ran 30 FPS with 48 ms frames among
/// 24 ms ones, against a steady 41 FPS). A frame that ran less than it was allowed (it was not
/// behind) carries less than one step.
pub fn next_allowance(budget_steps: f32, allowed: f32, ran: u64, limit: u32) -> (u32, f32) {
    let carried = (allowed - ran as f32).clamp(0.0, 0.999);
    let carried = if carried.is_nan() { 0.0 } else { carried };
    let allowed = budget_steps + carried;
    let most = (budget_steps * (1.0 + OVERRUN))
        .floor()
        .max(budget_steps.floor());
    (whole_steps(allowed.min(most), limit), allowed)
}

/// The virtual time the next frame may add so that it runs at most `max_steps` fixed steps of
/// `dt`, with `overstep` already accumulated: as much as fits under `max_steps + 1` steps.
///
/// A cap of `max_steps·dt` ran the same number of steps but dropped each long frame's remainder
/// beyond them, the part of a step it had not yet used. Now only what would take a whole step
/// more is dropped. At res 200 on the 16-core device (106,908 particles, about 13 ms a step,
/// two steps a frame allowed) that took pacing from 58.9–59.1 to 59.3 fixed steps a second in
/// three interleaved pairs at about 210 FPS (2026-12-22); pacing off runs 60.0. What is still
/// lost goes on frames longer than three steps, where a step needed many sub-steps.
pub fn paced_max_delta(dt: Duration, max_steps: u32, overstep: Duration) -> Duration {
    frame_room(dt, max_steps)
        .saturating_sub(overstep)
        .max(dt * max_steps.max(1) / 2)
}

/// The most time a frame capped at `max_steps` may hand the fixed loop, its carried overstep
/// included: less than `max_steps + 1` steps, so that it runs at most `max_steps`.
fn frame_room(dt: Duration, max_steps: u32) -> Duration {
    (dt * (max_steps.max(1) + 1)).saturating_sub(Duration::from_micros(1))
}

/// The virtual time a frame's clock update dropped: what the real delta brought beyond the cap,
/// at the clock's effective speed (0 while paused).
pub fn dropped_time(real_delta: Duration, max_delta: Duration, speed: f64) -> Duration {
    let speed = if speed.is_finite() {
        speed.max(0.0)
    } else {
        0.0
    };
    real_delta.saturating_sub(max_delta).mul_f64(speed)
}

/// How much of `debt` a frame may add to the fixed clock: what keeps the time it runs
/// (`overstep` carried in, `delta` of its own, the repayment) under `max_steps + 1` steps, the
/// same room [`paced_max_delta`] gives, so a repaying frame runs no more steps than its cap.
pub fn repayment(
    debt: Duration,
    dt: Duration,
    max_steps: u32,
    overstep: Duration,
    delta: Duration,
) -> Duration {
    debt.min(frame_room(dt, max_steps).saturating_sub(overstep + delta))
}

/// Smoothing of the measured times (weight of the newest sample).
const SMOOTHING: f32 = 0.3;

fn start_fixed_loop(
    mut pacing: ResMut<Pacing>,
    clock: Res<SimClock>,
    real: Res<Time<Real>>,
    virt: Res<Time<Virtual>>,
    mut fixed: ResMut<Time<Fixed>>,
) {
    repay_debt(&mut pacing, &real, &virt, &mut fixed);
    let now = Instant::now();
    // The rest of the frame is its wall time less its physics: drawing that overlaps the steps
    // (Bevy renders the previous frame in parallel) costs the frame nothing extra.
    if let Some((start, physics_ms)) = pacing.previous {
        let other = ((now - start).as_secs_f32() * 1e3 - physics_ms).max(0.0);
        pacing.other_ms += SMOOTHING * (other - pacing.other_ms);
    }
    pacing.started = Some((now, clock.steps));
}

/// Adds what the cap dropped this frame to the debt, and repays what the frame has room for.
/// Only a cap that pacing set counts: Bevy's own 250 ms cap (pacing off or not limiting) drops
/// time as Bevy does.
fn repay_debt(
    pacing: &mut Pacing,
    real: &Time<Real>,
    virt: &Time<Virtual>,
    fixed: &mut Time<Fixed>,
) {
    pacing.repaid = Duration::ZERO;
    let dropped = dropped_time(real.delta(), virt.max_delta(), virt.effective_speed_f64());
    if !pacing.limiting {
        pacing.lost += dropped + pacing.debt;
        pacing.debt = Duration::ZERO;
        return;
    }
    let owed = pacing.debt + dropped;
    pacing.debt = owed.min(MAX_DEBT);
    pacing.lost += owed - pacing.debt;
    let repay = repayment(
        pacing.debt,
        fixed.timestep(),
        pacing.max_steps,
        fixed.overstep(),
        virt.delta(),
    );
    if repay > Duration::ZERO {
        fixed.accumulate_overstep(repay);
        pacing.debt -= repay;
        pacing.repaid = repay;
    }
}

fn finish_fixed_loop(
    mut pacing: ResMut<Pacing>,
    settings: Res<PacingSettings>,
    clock: Res<SimClock>,
    fixed: Res<Time<Fixed>>,
    real: Res<Time<Real>>,
    mut virt: ResMut<Time<Virtual>>,
) {
    if real.delta_secs() > 0.0 {
        let run = virt.delta_secs() + pacing.repaid.as_secs_f32();
        let speed = (run / real.delta_secs()).min(1.0);
        pacing.sim_speed += SMOOTHING * (speed - pacing.sim_speed);
    }
    let now = Instant::now();
    let Some((start, steps_before)) = pacing.started.take() else {
        return;
    };
    let physics_ms = (now - start).as_secs_f32() * 1e3;
    pacing.previous = Some((start, physics_ms));
    let steps = clock.steps.saturating_sub(steps_before);
    if steps > 0 {
        let per_step = physics_ms / steps as f32;
        pacing.step_ms = if pacing.step_ms == 0.0 {
            per_step
        } else {
            pacing.step_ms + SMOOTHING * (per_step - pacing.step_ms)
        };
    }
    let dt = fixed.timestep();
    let limit = (BEVY_MAX_DELTA.as_secs_f64() / dt.as_secs_f64())
        .round()
        .max(1.0) as u32;
    (pacing.max_steps, pacing.allowed) = if settings.enabled && pacing.step_ms > 0.0 {
        let budget = steps_in_budget(pacing.step_ms, pacing.other_ms, settings.min_fps);
        next_allowance(budget, pacing.allowed, steps, limit)
    } else {
        (limit, limit as f32)
    };
    pacing.limiting = pacing.max_steps < limit;
    let max_delta = if pacing.limiting {
        paced_max_delta(dt, pacing.max_steps, fixed.overstep())
    } else {
        BEVY_MAX_DELTA
    };
    if virt.max_delta() != max_delta {
        virt.set_max_delta(max_delta);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cap without a carried fraction: the whole steps of the budget.
    fn max_steps_per_frame(step_ms: f32, other_ms: f32, min_fps: f32, limit: u32) -> u32 {
        whole_steps(steps_in_budget(step_ms, other_ms, min_fps), limit)
    }

    #[test]
    fn cheap_steps_catch_up_fully() {
        // 2 ms steps, 5 ms of drawing: 30 FPS leaves 28 ms, 14 steps.
        assert_eq!(max_steps_per_frame(2.0, 5.0, 30.0, 15), 14);
        assert_eq!(max_steps_per_frame(0.5, 5.0, 30.0, 15), 15);
    }

    #[test]
    fn a_paced_frame_runs_at_most_its_steps_and_keeps_the_rest_of_a_step() {
        let dt = Duration::from_secs_f64(1.0 / 60.0);
        // Bevy's fixed loop: the steps a frame runs and the overstep it leaves.
        let run = |overstep: Duration, delta: Duration, max_delta: Duration| {
            let total = overstep + delta.min(max_delta);
            let steps = (total.as_secs_f64() / dt.as_secs_f64()).floor() as u32;
            (steps, total - dt * steps)
        };
        for max_steps in [1, 2, 5] {
            for overstep_ms in [0.0, 5.0, 16.0] {
                let overstep = Duration::from_secs_f64(overstep_ms / 1e3);
                let cap = paced_max_delta(dt, max_steps, overstep);
                // However long the frame, no more than `max_steps` steps.
                let (steps, _) = run(overstep, Duration::from_secs(1), cap);
                assert!(steps <= max_steps, "{steps} > {max_steps}");
                assert!(
                    steps + 1 >= max_steps,
                    "{steps} steps for a cap of {max_steps}"
                );
            }
        }
        // Two steps allowed, 4 ms carried over, a 40 ms frame: two steps run and the 10.7 ms
        // left stays for the next frame (the old cap of 33.3 ms kept 4 ms and dropped 6.7).
        let overstep = Duration::from_millis(4);
        let (steps, left) = run(
            overstep,
            Duration::from_millis(40),
            paced_max_delta(dt, 2, overstep),
        );
        assert_eq!(steps, 2);
        assert!((left.as_secs_f64() - 0.0107).abs() < 1e-4, "{left:?}");
    }

    #[test]
    fn steps_dearer_than_the_budget_run_one_a_frame() {
        // 55 ms steps (106,908 particles) behind a 5 ms frame: one step, ~17 FPS.
        assert_eq!(max_steps_per_frame(55.0, 5.0, 30.0, 15), 1);
    }

    #[test]
    fn slow_drawing_leaves_physics_as_much_time_as_drawing() {
        // lavapipe: 220 ms to draw, 8 ms steps: physics may take 220 ms, capped at 15 steps.
        assert_eq!(max_steps_per_frame(8.0, 220.0, 30.0, 15), 15);
        assert_eq!(max_steps_per_frame(30.0, 100.0, 30.0, 15), 3);
    }

    #[test]
    fn nonsense_settings_still_give_at_least_one_step() {
        assert_eq!(max_steps_per_frame(0.0, 0.0, 0.0, 15), 15);
        assert_eq!(max_steps_per_frame(f32::MAX, 0.0, 1e9, 15), 1);
        assert_eq!(max_steps_per_frame(1.0, 0.0, 30.0, 0), 1);
        // Unknown cost: Bevy's own cap.
        assert_eq!(max_steps_per_frame(f32::NAN, f32::NAN, f32::NAN, 15), 15);
    }

    #[test]
    fn a_capped_frame_drops_what_came_beyond_its_cap_at_the_clock_speed() {
        let ms = Duration::from_millis;
        assert_eq!(dropped_time(ms(200), ms(30), 1.0), ms(170));
        assert_eq!(dropped_time(ms(200), ms(30), 0.5), ms(85));
        assert_eq!(dropped_time(ms(20), ms(30), 1.0), Duration::ZERO);
        // Paused (effective speed 0) or nonsense: nothing owed.
        assert_eq!(dropped_time(ms(200), ms(30), 0.0), Duration::ZERO);
        assert_eq!(dropped_time(ms(200), ms(30), f64::NAN), Duration::ZERO);
    }

    #[test]
    fn repaying_debt_never_lets_a_frame_run_more_steps_than_its_cap() {
        let dt = Duration::from_secs_f64(1.0 / 60.0);
        let debt = Duration::from_millis(100);
        for max_steps in [1, 2, 4] {
            for overstep_ms in [0.0, 5.0, 16.0] {
                for delta_ms in [0.0, 1.0, 8.0, 30.0] {
                    let overstep = Duration::from_secs_f64(overstep_ms / 1e3);
                    let delta = Duration::from_secs_f64(delta_ms / 1e3)
                        .min(paced_max_delta(dt, max_steps, overstep));
                    let repay = repayment(debt, dt, max_steps, overstep, delta);
                    let total = overstep + delta + repay;
                    let steps = (total.as_secs_f64() / dt.as_secs_f64()).floor() as u32;
                    assert!(steps <= max_steps, "{steps} > {max_steps}");
                    // A frame with room uses it all (up to the debt).
                    assert!(
                        repay == debt || steps == max_steps,
                        "{max_steps} steps allowed, {steps} run, {repay:?} repaid"
                    );
                }
            }
        }
        // A small debt is repaid whole.
        let small = Duration::from_millis(3);
        assert_eq!(
            repayment(small, dt, 2, Duration::ZERO, Duration::from_millis(8)),
            small
        );
    }

    #[test]
    fn a_fractional_budget_is_carried_so_frames_average_it() {
        // 1.94 steps in the budget, every frame behind (it runs all it may): one or two steps a
        // frame, 194 in 100 frames, where whole steps alone would run 100.
        let (mut total, mut allowed) = (0u64, 1.94);
        let mut may = whole_steps(allowed, 15);
        for _ in 0..100 {
            assert!((1..=2).contains(&may), "{may} steps");
            total += may as u64;
            (may, allowed) = next_allowance(1.94, allowed, may as u64, 15);
        }
        assert!((193..=195).contains(&total), "{total} steps in 100 frames");
        // 4.95: four or five, 495.
        let (mut total, mut allowed) = (0u64, 4.95);
        let mut may = 4;
        for _ in 0..100 {
            total += may as u64;
            (may, allowed) = next_allowance(4.95, allowed, may as u64, 15);
        }
        assert!((494..=496).contains(&total), "{total} steps in 100 frames");
    }

    #[test]
    fn the_carried_fraction_takes_no_frame_more_than_a_tenth_past_its_budget() {
        // 1.4 steps: a second step would make the frame 43% longer than its budget, so one a
        // frame, however much is carried.
        let (mut may, mut allowed) = (1, 1.4);
        for _ in 0..50 {
            (may, allowed) = next_allowance(1.4, allowed, may as u64, 15);
            assert_eq!(may, 1);
        }
        // 2.8 steps: three is 7% past the budget, allowed.
        assert_eq!(next_allowance(2.8, 2.8, 2, 15).0, 3);
        // A frame that was not behind (allowed 2.9, ran none): the next may run 2 on a budget of
        // 2.4 (3 would be 25% past it), not 2.4 + 2.9.
        assert_eq!(next_allowance(2.4, 2.9, 0, 15).0, 2);
        assert_eq!(next_allowance(0.5, 40.0, 0, 15).0, 1);
        // The cap and nonsense.
        assert_eq!(next_allowance(40.0, 0.0, 0, 15).0, 15);
        assert_eq!(next_allowance(f32::NAN, f32::NAN, 3, 15).0, 15);
        assert_eq!(next_allowance(0.0, 0.0, 3, 15).0, 1);
    }
}
