//! A scripted drag: the obstacle swept back and forth through the water at a set speed.
//!
//! The stability matrix, `flipbox run --obstacle-path sweep` and the stress tests move the
//! obstacle the way a hand on the mouse does: each step names where the obstacle should be at its
//! end, and the obstacle gets the velocity that carries it there. The path runs along the tank at
//! 30% of its height, between 15% and 85% of its width, where the tank scene's water is deepest.

use glam::Vec2;

/// A target that moves at `speed` between two turning points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepPath {
    /// Left turning point, m.
    pub left: Vec2,
    /// Right turning point, m.
    pub right: Vec2,
    /// Speed along the path, m/s.
    pub speed: f32,
    /// Where the target is now, m.
    pub target: Vec2,
    /// The turning point it is heading for.
    pub heading: Vec2,
}

impl SweepPath {
    /// The path across a tank interior of `size` (m, from its lower-left inner corner `origin`),
    /// starting from `start` and heading left first.
    pub fn across(origin: Vec2, size: Vec2, start: Vec2, speed: f32) -> Self {
        let left = origin + Vec2::new(0.15 * size.x, 0.3 * size.y);
        let right = origin + Vec2::new(0.85 * size.x, 0.3 * size.y);
        Self {
            left,
            right,
            speed,
            target: start,
            heading: left,
        }
    }

    /// Advances the target by one step of `dt` seconds and returns it; at a turning point the
    /// target turns round.
    pub fn advance(&mut self, dt: f32) -> Vec2 {
        let mut travel = self.speed * dt;
        // At most two turns a step, even for a step longer than the path.
        for _ in 0..3 {
            let to_go = self.heading - self.target;
            let dist = to_go.length();
            if dist > travel {
                self.target += to_go / dist * travel;
                break;
            }
            self.target = self.heading;
            travel -= dist;
            self.heading = if self.heading == self.left {
                self.right
            } else {
                self.left
            };
        }
        self.target
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_moves_at_the_set_speed_and_turns_at_the_ends() {
        let mut path =
            SweepPath::across(Vec2::ZERO, Vec2::new(10.0, 2.0), Vec2::new(5.0, 0.6), 2.0);
        let first = path.advance(0.5);
        assert!((first - Vec2::new(4.0, 0.6)).length() < 1e-5, "{first}");
        // 10 m more: 2.5 m to the left end (x = 1.5), 7 m to the right end (x = 8.5), and
        // 0.5 m back.
        let mut p = first;
        for _ in 0..10 {
            p = path.advance(0.5);
        }
        assert!((p - Vec2::new(8.0, 0.6)).length() < 1e-4, "{p}");
        assert_eq!(path.heading, path.left);
        // A step longer than the whole path still ends on it.
        let p = path.advance(100.0);
        assert!(p.x >= 1.5 && p.x <= 8.5 && p.y == 0.6, "{p}");
    }
}
