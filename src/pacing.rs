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
//! particles near real time (49 steps/s at 4.7 FPS). Only how much simulated time passes per
//! frame changes: every step stays the same fixed step, so results do not depend on pacing.

use crate::fluid::SimClock;
use bevy::prelude::*;
use std::time::{Duration, Instant};

/// Bevy's own catch-up cap: 250 ms of virtual time, 15 steps at 60 Hz.
const BEVY_MAX_DELTA: Duration = Duration::from_millis(250);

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
    /// Whether the cap is below Bevy's, i.e. the simulation may run slower than real time.
    pub limiting: bool,
    /// Simulated time per real second, smoothed: below 1 the water runs in slow motion
    /// (whether pacing or Bevy's own cap dropped the time).
    pub sim_speed: f32,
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
            limiting: false,
            sim_speed: 1.0,
            started: None,
            previous: None,
        }
    }
}

/// Fixed steps one frame may run: enough to fill the frame budget of `min_fps` beside the rest
/// of the frame (`other_ms`), at least as much time as the rest of the frame, at least one step,
/// at most `limit`.
pub fn max_steps_per_frame(step_ms: f32, other_ms: f32, min_fps: f32, limit: u32) -> u32 {
    let min_fps = if min_fps.is_nan() {
        30.0
    } else {
        min_fps.clamp(1.0, 240.0)
    };
    let other_ms = other_ms.max(0.0);
    let budget = (1000.0 / min_fps - other_ms).max(other_ms);
    let steps = (budget / step_ms.max(1e-3)).floor();
    (steps.min(limit as f32) as u32).clamp(1, limit.max(1))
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
    let room = dt * (max_steps.max(1) + 1);
    room.saturating_sub(overstep)
        .saturating_sub(Duration::from_micros(1))
        .max(dt * max_steps.max(1) / 2)
}

/// Smoothing of the measured times (weight of the newest sample).
const SMOOTHING: f32 = 0.3;

fn start_fixed_loop(mut pacing: ResMut<Pacing>, clock: Res<SimClock>) {
    let now = Instant::now();
    // The rest of the frame is its wall time less its physics: drawing that overlaps the steps
    // (Bevy renders the previous frame in parallel) costs the frame nothing extra.
    if let Some((start, physics_ms)) = pacing.previous {
        let other = ((now - start).as_secs_f32() * 1e3 - physics_ms).max(0.0);
        pacing.other_ms += SMOOTHING * (other - pacing.other_ms);
    }
    pacing.started = Some((now, clock.steps));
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
        let speed = (virt.delta_secs() / real.delta_secs()).min(1.0);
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
    pacing.max_steps = if settings.enabled && pacing.step_ms > 0.0 {
        max_steps_per_frame(pacing.step_ms, pacing.other_ms, settings.min_fps, limit)
    } else {
        limit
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
}
