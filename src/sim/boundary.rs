//! Solid boundaries: the tank walls and circular obstacles.
//!
//! Two halves of one condition. On the particles, nothing may end a step inside a solid: a
//! particle inside an obstacle is moved to its surface and takes the obstacle's normal velocity
//! (keeping its own tangential slip), and the tank clamps positions and stops motion into a wall.
//! On the grid, obstacle cells are marked [`CellType::Solid`](super::CellType::Solid) and the
//! faces around them carry the obstacle's velocity, so the projection sees a moving wall and the
//! obstacle pushes water. (Müller's #18 demo only sets face velocities and leaves obstacle cells
//! fluid, so water flows through the obstacle in the pressure solve.)

use super::MacGrid;
use glam::Vec2;

/// A circular solid that moves with a given velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// Centre, m.
    pub position: Vec2,
    /// Velocity, m/s (from the mouse drag in the sandbox).
    pub velocity: Vec2,
    /// Radius, m.
    pub radius: f32,
}

impl Obstacle {
    /// An obstacle at rest.
    pub fn at_rest(position: Vec2, radius: f32) -> Self {
        Self {
            position,
            velocity: Vec2::ZERO,
            radius,
        }
    }
}

/// The region particle centres may occupy: the tank interior shrunk by one particle radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tank {
    /// Lowest allowed particle centre, m.
    pub min: Vec2,
    /// Highest allowed particle centre, m.
    pub max: Vec2,
}

impl Tank {
    /// The particle region of `grid` for particles of `radius`.
    pub fn of_grid(grid: &MacGrid, radius: f32) -> Self {
        Self {
            min: grid.interior_min() + Vec2::splat(radius),
            max: grid.interior_max() - Vec2::splat(radius),
        }
    }

    /// Whether a particle centre lies inside (walls included).
    #[inline]
    pub fn contains(&self, p: Vec2) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// Moves obstacles by their velocity over `dt`, keeping them inside the tank interior.
pub fn advance_obstacles(obstacles: &mut [Obstacle], grid: &MacGrid, dt: f32) {
    for o in obstacles {
        let lo = grid.interior_min() + Vec2::splat(o.radius);
        let hi = (grid.interior_max() - Vec2::splat(o.radius)).max(lo);
        o.position = (o.position + o.velocity * dt).clamp(lo, hi);
    }
}

/// Marks the tank walls and every obstacle solid on the grid, with the obstacles' velocities.
pub fn mark_solids(grid: &mut MacGrid, obstacles: &[Obstacle]) {
    grid.reset_solids();
    for o in obstacles {
        grid.mark_solid_circle(o.position, o.radius, o.velocity);
    }
}

/// Resolves particle collisions with obstacles and the tank walls.
///
/// Obstacles first, then walls, twice, so a particle squeezed between an obstacle and a wall
/// ends at the best place available; anything still inside a solid shows up as a leak in the
/// diagnostics.
///
/// The walls always clamp positions, but stop the velocity into them only when `stop_at_walls`
/// is set (no grid solve). With the grid solve on, the wall faces already enforce
/// no-penetration in the projection; zeroing the velocity of just the particles that touch the
/// floor as well would give them a velocity unlike their neighbours', which FLIP turns into a
/// spurious kick (still water resting on the floor would bounce at about `0.6·g·dt`).
pub fn collide_particles(
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    obstacles: &[Obstacle],
    tank: Tank,
    radius: f32,
    stop_at_walls: bool,
) {
    for (p, v) in positions.iter_mut().zip(velocities.iter_mut()) {
        for _ in 0..2 {
            for o in obstacles {
                let reach = o.radius + radius;
                let d = *p - o.position;
                let d2 = d.length_squared();
                if d2 >= reach * reach {
                    continue;
                }
                let dist = d2.sqrt();
                // A particle exactly at the centre leaves upwards.
                let n = if dist > 1e-9 { d / dist } else { Vec2::Y };
                *p = o.position + n * reach;
                let vn = v.dot(n);
                let on = o.velocity.dot(n);
                if vn < on {
                    *v += (on - vn) * n;
                }
            }
            let clamped = p.clamp(tank.min, tank.max);
            if stop_at_walls {
                if clamped.x != p.x {
                    v.x = 0.0;
                }
                if clamped.y != p.y {
                    v.y = 0.0;
                }
            }
            *p = clamped;
        }
        // A NaN from upstream would poison the grid: park it at the tank centre, at rest.
        if !p.is_finite() || !v.is_finite() {
            *p = (tank.min + tank.max) * 0.5;
            *v = Vec2::ZERO;
        }
    }
}

/// Particles inside an obstacle or outside the tank: should always be zero.
pub fn count_leaks(positions: &[Vec2], obstacles: &[Obstacle], tank: Tank) -> usize {
    // A small slack absorbs float rounding of the surface projection.
    let slack = 1e-5;
    positions
        .iter()
        .filter(|p| {
            !p.is_finite()
                || p.x < tank.min.x - slack
                || p.y < tank.min.y - slack
                || p.x > tank.max.x + slack
                || p.y > tank.max.y + slack
                || obstacles
                    .iter()
                    .any(|o| p.distance(o.position) < o.radius - slack)
        })
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn particle_inside_obstacle_moves_to_surface_with_its_normal_velocity() {
        let tank = Tank {
            min: Vec2::ZERO,
            max: Vec2::splat(10.0),
        };
        let o = Obstacle {
            position: Vec2::splat(5.0),
            velocity: Vec2::new(2.0, 0.0),
            radius: 1.0,
        };
        let mut p = [Vec2::new(5.5, 5.0)];
        let mut v = [Vec2::new(0.0, 1.0)];
        collide_particles(&mut p, &mut v, &[o], tank, 0.1, false);
        assert!((p[0].distance(o.position) - 1.1).abs() < 1e-5);
        assert!((v[0] - Vec2::new(2.0, 1.0)).length() < 1e-6, "v = {}", v[0]);
        assert_eq!(count_leaks(&p, &[o], tank), 0);
    }

    #[test]
    fn walls_clamp_and_stop_motion_only_without_a_grid() {
        let tank = Tank {
            min: Vec2::ZERO,
            max: Vec2::ONE,
        };
        for stop in [true, false] {
            let mut p = [Vec2::new(-0.2, 1.5)];
            let mut v = [Vec2::new(-3.0, 2.0)];
            collide_particles(&mut p, &mut v, &[], tank, 0.0, stop);
            assert_eq!(p[0], Vec2::new(0.0, 1.0));
            assert_eq!(
                v[0],
                if stop {
                    Vec2::ZERO
                } else {
                    Vec2::new(-3.0, 2.0)
                }
            );
        }
    }
}
