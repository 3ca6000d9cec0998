//! CFL sub-stepping: split a step only when something would cross too many cells in it.
//!
//! Particles and obstacles that move more than a cell or two per step skip past the grid's
//! information and through thin walls of water. Bridson (*Fluid Simulation for Computer
//! Graphics*, §3.2) picks the sub-step from the largest speed; here a step of `dt` is cut into
//! `ceil(max_speed·dt / (max_cfl·h))` equal sub-steps, capped so a huge `dt` degrades instead of
//! stalling. At the default 60 Hz and `max_cfl` 5 the tank rarely needs more than one. Obstacles
//! also split the step by their own size ([`obstacle_substeps`]), so a fast disk never jumps over
//! the water in its path.

use super::Obstacle;
use glam::Vec2;

/// Sub-steps needed for `dt` when the fastest thing moves at `max_speed` m/s on cells of size
/// `cell_size`, between 1 and `max_substeps`.
pub fn substeps(max_speed: f32, dt: f32, cell_size: f32, max_cfl: f32, max_substeps: u32) -> u32 {
    if !(max_speed.is_finite() && dt > 0.0) {
        return max_substeps.max(1);
    }
    let cells = max_speed * dt / (max_cfl * cell_size);
    (cells.ceil() as u32).clamp(1, max_substeps.max(1))
}

/// Largest distance anything may close on an obstacle in one sub-step, as a fraction of its
/// radius.
///
/// A particle that closes by `D` on a disk of radius `R` between two collision passes, at a
/// lateral offset `y` from its centre, is pushed out of the far side once
/// `D > R² / √(R² − y²) ≥ R`: it tunnels. Three fifths of a radius keeps every particle on the
/// side it came from, with a margin for the velocity changing within the step.
pub const OBSTACLE_TRAVEL: f32 = 0.6;

/// Sub-steps so that nothing moves by more than [`OBSTACLE_TRAVEL`] of an obstacle's radius
/// relative to it in one: the obstacle itself, and every particle whose straight path this step
/// enters the disk, at its whole relative speed (one pass over the particles, a closest-approach
/// test per obstacle).
/// `fastest` is the largest particle speed, m/s, which bounds how far away a particle can start
/// and still reach an obstacle; `margin`, m, is how far separation and collisions may push a
/// particle off its straight path within the step (the sandbox passes a particle diameter).
pub fn obstacle_substeps(
    obstacles: &[Obstacle],
    positions: &[Vec2],
    velocities: &[Vec2],
    fastest: f32,
    dt: f32,
    margin: f32,
    max_substeps: u32,
) -> u32 {
    let mut closing = own_speeds(obstacles);
    closing_speeds(
        obstacles,
        positions,
        velocities,
        fastest,
        dt,
        margin,
        &mut closing,
    );
    substeps_for_closing(obstacles, &closing, dt, max_substeps)
}

/// Each obstacle's own speed: where [`closing_speeds`] starts.
pub fn own_speeds(obstacles: &[Obstacle]) -> Vec<f32> {
    obstacles.iter().map(|o| o.velocity.length()).collect()
}

/// Raises `closing[k]` (obstacle `k`'s own speed to start with, see [`own_speeds`]) to the
/// relative speed of every particle whose straight path this step comes within `margin` of the
/// disk ([`obstacle_substeps`]).
///
/// Only maxima are taken, so the particles may be cut into parts and the parts' results
/// combined by `max` in any order: the same bits as one pass.
pub fn closing_speeds(
    obstacles: &[Obstacle],
    positions: &[Vec2],
    velocities: &[Vec2],
    fastest: f32,
    dt: f32,
    margin: f32,
    closing: &mut [f32],
) {
    for (o, relative) in obstacles.iter().zip(closing.iter_mut()) {
        if o.radius <= 0.0 {
            continue;
        }
        let reach = o.radius + (fastest + o.velocity.length()) * dt;
        let reach2 = reach * reach;
        for (p, v) in positions.iter().zip(velocities) {
            let d = *p - o.position;
            let d2 = d.length_squared();
            if d2 < reach2 && d2 > 0.0 {
                // Only particles whose straight path this step (relative to the disk) comes
                // within `margin` of it can cross it, and for them the whole relative speed
                // counts, not only its radial part: a particle grazing the rim at speed cuts
                // through a sliver of the disk and out again between two collision passes. A
                // 600 s sweep at 20 m/s showed it, at a radial approach far under the limit,
                // for a particle whose path missed the disk by 0.2 mm until separation pushed
                // it 19 mm closer.
                let rel = *v - o.velocity;
                let rr = rel.length_squared();
                let t = if rr > 0.0 {
                    (-d.dot(rel) / rr).clamp(0.0, dt)
                } else {
                    0.0
                };
                let near = o.radius + margin;
                if (d + rel * t).length_squared() < near * near {
                    *relative = relative.max(rr.sqrt());
                }
            }
        }
    }
}

/// Sub-steps for the closing speeds of [`closing_speeds`], between 1 and `max_substeps`.
pub fn substeps_for_closing(
    obstacles: &[Obstacle],
    closing: &[f32],
    dt: f32,
    max_substeps: u32,
) -> u32 {
    let mut worst = 0.0f32;
    for (o, &relative) in obstacles.iter().zip(closing) {
        if o.radius > 0.0 {
            worst = worst.max(relative * dt / (OBSTACLE_TRAVEL * o.radius));
        }
    }
    if !worst.is_finite() {
        return max_substeps.max(1);
    }
    (worst.ceil() as u32).clamp(1, max_substeps.max(1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::BodyKind;

    #[test]
    fn fast_obstacle_splits_the_step_by_its_own_size() {
        let slow = Obstacle {
            position: Vec2::ONE,
            velocity: Vec2::new(4.0, 0.0),
            radius: 0.15,
            kind: BodyKind::Draggable,
        };
        let dt = 1.0 / 60.0;
        // 4 m/s over 1/60 s is 0.067 m, under 0.6 of 0.15 m: one step.
        assert_eq!(obstacle_substeps(&[slow], &[], &[], 0.0, dt, 0.02, 10), 1);
        // 20 m/s is 0.33 m a step, 3.7 times 0.09 m: four sub-steps.
        let fast = Obstacle {
            velocity: Vec2::new(0.0, -20.0),
            ..slow
        };
        assert_eq!(
            obstacle_substeps(&[slow, fast], &[], &[], 0.0, dt, 0.02, 10),
            4
        );
        assert_eq!(obstacle_substeps(&[fast], &[], &[], 0.0, dt, 0.02, 2), 2);
        assert_eq!(obstacle_substeps(&[], &[], &[], 0.0, dt, 0.02, 10), 1);
        // A particle flying at the slow disk at 10 m/s closes at 14 m/s, 0.23 m a step: three
        // sub-steps; the same particle far away changes nothing.
        let near = [Vec2::new(1.2, 1.0)];
        let far = [Vec2::new(5.0, 5.0)];
        let v = [Vec2::new(-10.0, 0.0)];
        assert_eq!(obstacle_substeps(&[slow], &near, &v, 10.0, dt, 0.02, 10), 3);
        assert_eq!(obstacle_substeps(&[slow], &far, &v, 10.0, dt, 0.02, 10), 1);
    }

    #[test]
    fn water_grazing_the_rim_fast_splits_the_step_and_water_passing_clear_does_not() {
        let still = Obstacle::at_rest(Vec2::ONE, 0.15);
        let dt = 1.0 / 60.0;
        // 20 m/s along a chord 0.14 m below the centre: no radial approach to speak of, but
        // 0.33 m a step through a 0.11 m sliver of the disk. 0.33 / 0.09: four sub-steps.
        let graze = [Vec2::new(1.3, 0.86)];
        let v = [Vec2::new(-20.0, 0.0)];
        assert_eq!(
            obstacle_substeps(&[still], &graze, &v, 20.0, dt, 0.02, 10),
            4
        );
        // The same stream 0.2 m below the centre never touches the disk.
        let clear = [Vec2::new(1.3, 0.8)];
        assert_eq!(
            obstacle_substeps(&[still], &clear, &v, 20.0, dt, 0.02, 10),
            1
        );
        // A path missing the rim by 2 mm counts within the margin (separation may push the
        // particle that far), not without it.
        let near_miss = [Vec2::new(1.3, 0.848)];
        assert_eq!(
            obstacle_substeps(&[still], &near_miss, &v, 20.0, dt, 0.02, 10),
            4
        );
        assert_eq!(
            obstacle_substeps(&[still], &near_miss, &v, 20.0, dt, 0.0, 10),
            1
        );
        // Moving away from the disk: nothing to cross.
        let away = [Vec2::new(1.3, 0.86)];
        let out = [Vec2::new(20.0, 0.0)];
        assert_eq!(
            obstacle_substeps(&[still], &away, &out, 20.0, dt, 0.02, 10),
            1
        );
    }

    #[test]
    fn slow_flow_takes_one_step_and_fast_flow_splits() {
        assert_eq!(substeps(0.5, 1.0 / 60.0, 0.03, 2.0, 10), 1);
        // 10 m/s over 1/60 s is 5.6 cells of 3 cm: three sub-steps of at most 2 cells.
        assert_eq!(substeps(10.0, 1.0 / 60.0, 0.03, 2.0, 10), 3);
        assert_eq!(substeps(1000.0, 0.1, 0.03, 2.0, 10), 10);
        assert_eq!(substeps(f32::NAN, 0.1, 0.03, 2.0, 10), 10);
    }
}
