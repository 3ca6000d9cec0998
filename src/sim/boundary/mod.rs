//! Solid boundaries: the tank walls and circular obstacles.
//!
//! Two halves of one condition. On the particles, nothing may end a step inside a solid: a
//! particle inside an obstacle is moved to its surface and takes the obstacle's normal velocity
//! (keeping its own tangential slip), and the tank clamps positions and stops motion into a wall.
//! On the grid, obstacle cells are marked [`CellType::Solid`](super::CellType::Solid) and the
//! faces around them carry the obstacle's velocity, so the projection sees a moving wall and the
//! obstacle pushes water. (Müller's #18 demo only sets face velocities and leaves obstacle cells
//! fluid, so water flows through the obstacle in the pressure solve.)
//!
//! The user's walls ([`Walls`]) are solid cells: on the grid they join the border, on the
//! particles they stop a centre one radius short of their faces, along its path, so a fast
//! particle stops at the first wall it meets instead of jumping a thin one.

mod untouched;

use super::{MacGrid, Walls, cut_faces};
use glam::Vec2;

/// How an obstacle moves.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum BodyKind {
    /// Fixed where the scene puts it.
    Static,
    /// Moved by the mouse (and scripted sweeps); at rest otherwise.
    #[default]
    Draggable,
    /// Moved by the water, gravity and contact ([`super::bodies`]).
    Free {
        /// Density, kg/m³ (water is 1000).
        density: f32,
    },
}

/// A circular solid that moves with a given velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// Centre, m.
    pub position: Vec2,
    /// Velocity, m/s (from the mouse drag in the sandbox, or the water for a free body).
    pub velocity: Vec2,
    /// Radius, m.
    pub radius: f32,
    /// How it moves.
    pub kind: BodyKind,
}

impl Obstacle {
    /// A draggable obstacle at rest.
    pub fn at_rest(position: Vec2, radius: f32) -> Self {
        Self {
            position,
            velocity: Vec2::ZERO,
            radius,
            kind: BodyKind::Draggable,
        }
    }

    /// A free body of `density` kg/m³ at rest.
    pub fn free(position: Vec2, radius: f32, density: f32) -> Self {
        Self {
            kind: BodyKind::Free { density },
            ..Self::at_rest(position, radius)
        }
    }

    /// The density of a free body; `None` for one moved by hand or fixed.
    pub fn density(&self) -> Option<f32> {
        match self.kind {
            BodyKind::Free { density } => Some(density),
            _ => None,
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
    /// Thickness of the walls around it, m (one cell on the grid): a particle that a step
    /// carries past a whole wall has left the tank.
    pub wall: f32,
}

impl Tank {
    /// The particle region of `grid` for particles of `radius`.
    pub fn of_grid(grid: &MacGrid, radius: f32) -> Self {
        Self {
            min: grid.interior_min() + Vec2::splat(radius),
            max: grid.interior_max() - Vec2::splat(radius),
            wall: grid.cell_size,
        }
    }

    /// Whether a particle centre lies inside (walls included).
    #[inline]
    pub fn contains(&self, p: Vec2) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// Marks the tank walls, the user's walls and every obstacle solid on the grid, with the
/// obstacles' velocities. With `cut`, obstacles that are not free bodies cut the faces they
/// cross instead of being voxelised ([`cut_faces`]).
pub fn mark_solids(grid: &mut MacGrid, obstacles: &[Obstacle], walls: &Walls, cut: bool) {
    grid.reset_solids();
    if walls.any() && walls.cells.len() == grid.solid.len() {
        for (s, &w) in grid.solid.iter_mut().zip(&walls.cells) {
            *s |= w;
        }
    }
    let cuts = |o: &Obstacle| cut && o.density().is_none();
    if obstacles.iter().any(cuts) {
        cut_faces::reset(grid);
    } else {
        cut_faces::clear(grid);
    }
    for o in obstacles {
        if cuts(o) {
            cut_faces::cut_circle(grid, o.position, o.radius, o.velocity);
        } else {
            grid.mark_solid_circle(o.position, o.radius, o.velocity);
        }
    }
    cut_faces::finish(grid);
}

/// What the collision stage found, counted *before* it corrected anything.
///
/// A repaired particle is still counted: the correction that follows hides the fault from every
/// later check, so the count is the only record of it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LeakCount {
    /// Particle centres found, before correction, further beyond a tank wall than a sub-step can
    /// carry them: through the wall and more than `max_cfl` cells past it, a motion the CFL plan
    /// did not allow for. (Entering the wall is ordinary contact: every FLIP step carries some
    /// particles a little past the wall face, and the clamp puts them back where a continuous
    /// collision would have stopped them.)
    pub escaped: usize,
    /// Particles whose path this sub-step, seen from the obstacle, crossed an obstacle: out the
    /// other side, or so deep that the push-out sends them to the far side.
    pub tunnelled: usize,
    /// Particles still inside a solid or outside the tank after correction.
    pub unresolved: usize,
}

impl LeakCount {
    /// Every leak found.
    pub fn total(&self) -> usize {
        self.escaped + self.tunnelled + self.unresolved
    }
}

impl std::ops::AddAssign for LeakCount {
    fn add_assign(&mut self, o: Self) {
        self.escaped += o.escaped;
        self.tunnelled += o.tunnelled;
        self.unresolved += o.unresolved;
    }
}

/// How far particles and obstacles moved this sub-step, so the collision stage can reconstruct
/// where each one started.
#[derive(Clone, Copy, Debug, Default)]
pub struct SubstepMotion<'a> {
    /// Sub-step length, s.
    pub dt: f32,
    /// Velocity gravity added after advection (the particle moved by `(v − dv)·dt`).
    pub dv: Vec2,
    /// Positions at the start of the sub-step, when kept (grid solve off); otherwise the start is
    /// reconstructed from the velocity.
    pub start: &'a [Vec2],
    /// How far past the tank's particle region a centre may be found before it counts as
    /// escaped, m: the wall plus the furthest a sub-step may carry it (`max_cfl` cells).
    pub escape: f32,
}

/// Whether the relative path `a → b` (particle minus obstacle centre, at the start and before
/// correction) crosses a disk of radius `r`: through its core (closer to the centre than
/// `r − margin`, so a particle sliding along the surface does not count), and then either out the
/// other side, or deep enough that pushing it out along `b` puts it on the far side from where it
/// entered.
#[inline]
fn crossed_disk(a: Vec2, b: Vec2, r: f32, margin: f32) -> bool {
    // Both ends beyond the same side of the disk's bounding box: no crossing (most particles,
    // cheaply).
    if (a.x > r && b.x > r)
        || (a.x < -r && b.x < -r)
        || (a.y > r && b.y > r)
        || (a.y < -r && b.y < -r)
    {
        return false;
    }
    let r2 = r * r;
    let core = (r - margin).max(0.0);
    if a.length_squared() < r2 {
        return false; // started inside: the last correction counted it as unresolved
    }
    let d = b - a;
    let dd = d.length_squared();
    if dd == 0.0 {
        return false;
    }
    let t = (-a.dot(d) / dd).clamp(0.0, 1.0);
    if (a + d * t).length_squared() >= core * core {
        return false; // the path misses the solid, or only grazes it
    }
    if b.length_squared() >= r2 {
        return true; // in one side, out the other
    }
    // Ends inside: the entry point, first root of |a + s·d| = r.
    let (ad, aa) = (a.dot(d), a.length_squared());
    let s = (-ad - (ad * ad - dd * (aa - r2)).max(0.0).sqrt()) / dd;
    let entry = a + d * s.max(0.0);
    entry.dot(b) < 0.0
}

/// Resolves particle collisions with obstacles, the user's walls and the tank walls, and counts
/// what it had to repair ([`LeakCount`]).
///
/// Obstacles first, then walls, twice, so a particle squeezed between an obstacle and a wall
/// ends at the best place available; anything still inside a solid is counted as unresolved.
/// Detection always uses `detect` (every obstacle) and `walls`; correction uses `obstacles`,
/// which is empty when collisions are switched off (and then `fix_walls` is false), so that
/// mode's leaks are counted too.
///
/// A path into the user's walls is cut where it first enters one (continuous collision), so a
/// particle the step carries several cells stops at the first wall face instead of jumping a
/// thin wall. What is counted as tunnelled is the particle's *net* motion over the sub-step: it
/// started on one side of a wall and ends on the other, whatever moved it there.
///
/// The walls always clamp positions, but stop the velocity into them only when `stop_at_walls`
/// is set (no grid solve). With the grid solve on, the wall faces already enforce
/// no-penetration in the projection; zeroing the velocity of just the particles that touch the
/// floor as well would give them a velocity unlike their neighbours', which FLIP turns into a
/// spurious kick (still water resting on the floor would bounce at about `0.6·g·dt`).
///
/// Non-finite particles are neither counted nor touched here: [`crate::sim::step::cull`] removes
/// and counts them.
#[expect(
    clippy::too_many_arguments,
    reason = "positions, velocities, the motion, two obstacle sets, the walls, the tank and flags"
)]
pub fn collide_particles(
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    motion: SubstepMotion,
    detect: &[Obstacle],
    obstacles: &[Obstacle],
    walls: (&Walls, bool),
    tank: Tank,
    radius: f32,
    stop_at_walls: bool,
) -> LeakCount {
    let skip = super::cpu::has_avx2();
    let solids = (detect, obstacles);
    collide_particles_with(
        positions,
        velocities,
        motion,
        solids,
        walls,
        tank,
        radius,
        stop_at_walls,
        skip,
    )
}

/// [`collide_particles`], skipping untouched groups of eight only if `skip` (tests compare both).
#[expect(
    clippy::too_many_arguments,
    reason = "collide_particles' arguments and the switch"
)]
fn collide_particles_with(
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    motion: SubstepMotion,
    (detect, obstacles): (&[Obstacle], &[Obstacle]),
    walls: (&Walls, bool),
    tank: Tank,
    radius: f32,
    stop_at_walls: bool,
    skip: bool,
) -> LeakCount {
    let (walls, fix_walls) = walls;
    let mut count = LeakCount::default();
    let beyond = Vec2::splat(motion.escape.max(radius + tank.wall));
    let limits = (tank.min - beyond, tank.max + beyond);
    let wall_margin = radius.max(0.0);
    // Groups of eight that touch nothing are skipped whole (see `untouched`); the user's walls
    // always go particle by particle.
    let fast = skip && !walls.any();
    let reach = untouched::Reach {
        motion: &motion,
        detect,
        obstacles,
        tank,
        radius,
    };
    let n = positions.len().min(velocities.len());
    let (mut next_group, mut skip_to) = (0, 0);
    for k in 0..n {
        if k < skip_to {
            continue;
        }
        if fast && k == next_group {
            next_group = k + 8;
            if untouched::all_eight(positions, velocities, k, reach) {
                skip_to = k + 8;
                continue;
            }
        }
        let (p, v) = (&mut positions[k], &mut velocities[k]);
        if !p.is_finite() || !v.is_finite() {
            continue;
        }
        // Detection, before any correction.
        let start = match motion.start.get(k) {
            Some(&s) => s,
            None => *p - (*v - motion.dv) * motion.dt,
        };
        let escaped = p.cmplt(limits.0).any() || p.cmpgt(limits.1).any();
        // A particle already inside an obstacle at the start was left there by the last
        // correction, which counted it as unresolved; only new crossings are counted here.
        let tunnelled = detect.iter().any(|o| {
            let before = start - (o.position - o.velocity * motion.dt);
            crossed_disk(before, *p - o.position, o.radius, radius.max(0.0))
        });
        count.escaped += escaped as usize;

        // Most particles touch nothing: inside the tank, clear of the user's walls and out of
        // every obstacle's reach, the passes below would leave them as they are and find no
        // leak, so they are skipped.
        let far = |o: &Obstacle| (*p - o.position).length_squared() >= (o.radius + radius).powi(2);
        let near_walls = walls.any() && walls.near(start, *p);
        if !near_walls
            && p.cmpge(tank.min).all()
            && p.cmple(tank.max).all()
            && obstacles.iter().all(far)
            && detect.iter().all(far)
        {
            count.tunnelled += (tunnelled && !escaped) as usize;
            continue;
        }
        if near_walls && fix_walls {
            // Stop at the first wall on the way.
            if let Some(q) = walls.first_free_before_wall(start, *p) {
                *p = q;
            }
        }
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
            if near_walls && fix_walls {
                let before = *p;
                walls.push_out(p, radius);
                if stop_at_walls {
                    if before.x != p.x {
                        v.x = 0.0;
                    }
                    if before.y != p.y {
                        v.y = 0.0;
                    }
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
        slide_out_of_squeeze(p, obstacles, tank, radius);
        if fix_walls && walls.any() {
            walls.escape_squeeze(p, obstacles, (tank.min, tank.max), radius);
        }
        let through_wall = near_walls && walls.crossed(start, *p, wall_margin);
        count.tunnelled += ((tunnelled || through_wall) && !escaped) as usize;
        count.unresolved += is_leak(*p, detect, walls, tank) as usize;
    }
    count
}

/// A particle the passes left inside an obstacle while against a tank wall (a body resting on
/// the floor squeezes the particles under it) slides along that wall to where the obstacle
/// leaves room, on the side of the obstacle it was on.
fn slide_out_of_squeeze(p: &mut Vec2, obstacles: &[Obstacle], tank: Tank, radius: f32) {
    for o in obstacles {
        let reach = o.radius + radius;
        if (*p - o.position).length_squared() >= reach * reach - 1e-9 {
            continue;
        }
        for axis in 0..2 {
            let other = 1 - axis;
            for bound in [tank.min[axis], tank.max[axis]] {
                if (p[axis] - bound).abs() > 1e-6 {
                    continue;
                }
                let off = bound - o.position[axis];
                let half = (reach * reach - off * off).max(0.0).sqrt() * (1.0 + 1e-4);
                let side = if p[other] >= o.position[other] {
                    1.0
                } else {
                    -1.0
                };
                p[other] =
                    (o.position[other] + side * half).clamp(tank.min[other], tank.max[other]);
            }
        }
    }
}

/// Whether a particle centre is inside an obstacle or a wall, or outside the tank (a small slack
/// absorbs float rounding of the surface projection).
#[inline]
pub fn is_leak(p: Vec2, obstacles: &[Obstacle], walls: &Walls, tank: Tank) -> bool {
    let slack = 1e-5;
    p.x < tank.min.x - slack
        || p.y < tank.min.y - slack
        || p.x > tank.max.x + slack
        || p.y > tank.max.y + slack
        || obstacles
            .iter()
            .any(|o| p.distance(o.position) < o.radius - slack)
        || (walls.any() && walls.contains_deeper_than(p, slack))
}

#[cfg(test)]
mod tests;
