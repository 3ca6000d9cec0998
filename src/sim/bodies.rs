//! Bodies that float: free disks moved by the water, by gravity and by contact.
//!
//! Two-way coupling in the manner of Batty, Bertails & Bridson (2007) and Carlson, Mucha &
//! Turk (2004), reduced to what a disk needs. Water → body: after each projection the pressure on
//! the faces between the body's cells and fluid cells is summed into an impulse (`p·dt` over a
//! face of length `h`; the projection's unknown is `p·dt/(ρ·h)`), extrapolated linearly from the
//! two fluid cells behind each face so that a staircase in hydrostatic water feels Archimedes'
//! force without a half-cell bias. Body → water: the body's cells are solid and their faces
//! carry its velocity ([`super::boundary::mark_solids`]), so the next projection pushes the water
//! aside. Pressure acts through a disk's centre, so a free-slip disk feels no torque and has no
//! rotation to track.
//!
//! The impulse is applied with the body's mass plus its added mass (`ρ·πR²`, the 2D cylinder's,
//! scaled by the wetted share of its faces): the projection measures the water's reaction to the
//! body's *old* velocity, `−m_a·(v − v_water)`, and dividing by `m + m_a` turns that into the
//! implicit update `(m·v + m_a·v_water + F·dt) / (m + m_a)`. Dividing by `m` alone overshoots
//! whenever the added mass exceeds the body's, the classic instability of light bodies under
//! weak coupling. The equilibrium, where the impulses cancel, does not depend on the mass used.
//!
//! Contacts are inelastic: a body meeting the tank, a wall cell or another body loses the part of
//! its velocity into it. A body's motion is cut into moves shorter than a quarter of its radius
//! and of a cell, so it cannot pass through a wall one cell thick.

use super::step::WATER_DENSITY;
use super::{BodyKind, CellType, MacGrid, Obstacle, Walls};
use glam::Vec2;
use std::f32::consts::PI;

/// Mass per metre of depth of a free body, kg/m (`None` for obstacles moved by hand).
pub fn mass(o: &Obstacle) -> Option<f32> {
    o.density().map(|d| d * PI * o.radius * o.radius)
}

/// Whether the centre of cell `(i, j)` lies inside `o` (the cells [`MacGrid::mark_solid_circle`]
/// makes solid).
#[inline]
fn covers(o: &Obstacle, grid: &MacGrid, i: isize, j: isize) -> bool {
    if i < 1 || j < 1 || i > grid.nx as isize - 2 || j > grid.ny as isize - 2 {
        return false;
    }
    let h = grid.cell_size;
    let c = (Vec2::new(i as f32, j as f32) + 0.5) * h;
    c.distance_squared(o.position) < o.radius * o.radius
}

/// The pressure impulse the last projection put on `o`, kg·m/s per metre of depth, and the
/// share of its boundary faces that touch water.
pub fn pressure_impulse(grid: &MacGrid, o: &Obstacle) -> (Vec2, f32) {
    let h = grid.cell_size;
    let lo = ((o.position - o.radius) / h).floor();
    let hi = ((o.position + o.radius) / h).floor();
    let (nx, ny) = (grid.nx as isize, grid.ny as isize);
    let fluid = |i: isize, j: isize| {
        i >= 0
            && j >= 0
            && i < nx
            && j < ny
            && grid.cell_type[(i + j * nx) as usize] == CellType::Fluid
    };
    let pressure = |i: isize, j: isize| grid.pressure[(i + j * nx) as usize];
    let mut impulse = Vec2::ZERO;
    let (mut faces, mut wet) = (0u32, 0u32);
    for j in lo.y as isize..=hi.y as isize {
        for i in lo.x as isize..=hi.x as isize {
            if !covers(o, grid, i, j) {
                continue;
            }
            for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                let (ni, nj) = (i + di, j + dj);
                if covers(o, grid, ni, nj) {
                    continue;
                }
                faces += 1;
                if !fluid(ni, nj) {
                    continue;
                }
                wet += 1;
                let near = pressure(ni, nj);
                let (fi, fj) = (ni + di, nj + dj);
                // Pressure at the face: linear from the two cells behind it when both are water.
                let at_face = if fluid(fi, fj) {
                    1.5 * near - 0.5 * pressure(fi, fj)
                } else {
                    near
                };
                // Water on the +x side pushes the body towards −x.
                impulse -= Vec2::new(di as f32, dj as f32) * at_face;
            }
        }
    }
    let share = if faces > 0 {
        wet as f32 / faces as f32
    } else {
        0.0
    };
    (impulse * WATER_DENSITY * h * h, share)
}

/// Gravity and the last projection's pressure on every free body over `dt`.
pub fn couple(grid: &MacGrid, obstacles: &mut [Obstacle], gravity: Vec2, dt: f32) {
    for o in obstacles.iter_mut() {
        let Some(m) = mass(o) else { continue };
        let (impulse, wet) = pressure_impulse(grid, o);
        let added = WATER_DENSITY * PI * o.radius * o.radius * wet;
        o.velocity += (impulse + m * gravity * dt) / m.max(added);
    }
}

/// Moves every obstacle by its velocity over `dt`. Hand-moved ones stay in the tank interior;
/// free bodies also meet the user's walls and each other (and hand-moved obstacles, which do not
/// give way).
pub fn advance(obstacles: &mut [Obstacle], grid: &MacGrid, walls: &Walls, dt: f32) {
    let (min, max) = (grid.interior_min(), grid.interior_max());
    let step_cap = 0.25 * grid.cell_size;
    let moves = obstacles
        .iter()
        .filter(|o| o.density().is_some())
        .map(|o| {
            let cap = step_cap.min(0.25 * o.radius).max(1e-6);
            ((o.velocity * dt).length() / cap).ceil() as u32
        })
        .max()
        .unwrap_or(0)
        .clamp(1, 1000);
    for o in obstacles.iter_mut() {
        if o.density().is_none() {
            let lo = min + Vec2::splat(o.radius);
            let hi = (max - Vec2::splat(o.radius)).max(lo);
            o.position = (o.position + o.velocity * dt).clamp(lo, hi);
        }
    }
    let sub = dt / moves as f32;
    for _ in 0..moves {
        for o in obstacles.iter_mut() {
            if o.density().is_some() {
                o.position += o.velocity * sub;
                keep_off_walls(o, min, max, walls);
            }
        }
        separate_bodies(obstacles);
        for o in obstacles.iter_mut() {
            if o.density().is_some() {
                keep_off_walls(o, min, max, walls);
            }
        }
    }
}

/// Removes the part of `v` that points against the contact normal `n` (inelastic contact).
#[inline]
fn stop_into(v: &mut Vec2, n: Vec2) {
    let vn = v.dot(n);
    if vn < 0.0 {
        *v -= vn * n;
    }
}

/// Keeps a free body inside the tank and out of the user's walls.
fn keep_off_walls(o: &mut Obstacle, min: Vec2, max: Vec2, walls: &Walls) {
    let lo = min + Vec2::splat(o.radius);
    let hi = (max - Vec2::splat(o.radius)).max(lo);
    for (axis, n) in [(0, Vec2::X), (1, Vec2::Y)] {
        if o.position[axis] < lo[axis] {
            o.position[axis] = lo[axis];
            stop_into(&mut o.velocity, n);
        }
        if o.position[axis] > hi[axis] {
            o.position[axis] = hi[axis];
            stop_into(&mut o.velocity, -n);
        }
    }
    let push = walls.push_disk_out(&mut o.position, o.radius);
    if push != Vec2::ZERO {
        stop_into(&mut o.velocity, push.normalize());
        o.position = o.position.clamp(lo, hi);
    }
}

/// Pushes overlapping bodies apart in inverse proportion to their masses (hand-moved obstacles
/// are immovable) and removes their closing speed, conserving momentum.
fn separate_bodies(obstacles: &mut [Obstacle]) {
    let n = obstacles.len();
    for a in 0..n {
        for b in a + 1..n {
            let (oa, ob) = (obstacles[a], obstacles[b]);
            let wa = mass(&oa).map_or(0.0, |m| 1.0 / m);
            let wb = mass(&ob).map_or(0.0, |m| 1.0 / m);
            if wa + wb == 0.0 {
                continue;
            }
            let d = ob.position - oa.position;
            let dist = d.length();
            let reach = oa.radius + ob.radius;
            if dist >= reach {
                continue;
            }
            let normal = if dist > 1e-9 { d / dist } else { Vec2::Y };
            let overlap = reach - dist;
            let (sa, sb) = (wa / (wa + wb), wb / (wa + wb));
            let closing = (ob.velocity - oa.velocity).dot(normal);
            let j = if closing < 0.0 {
                -closing / (wa + wb)
            } else {
                0.0
            };
            let [pa, pb] = obstacles
                .get_disjoint_mut([a, b])
                .expect("two distinct indices");
            pa.position -= normal * overlap * sa;
            pb.position += normal * overlap * sb;
            pa.velocity -= normal * j * wa;
            pb.velocity += normal * j * wb;
        }
    }
}

/// The first free body, for the CSV's `body_*` columns.
pub fn first_free(obstacles: &[Obstacle]) -> Option<&Obstacle> {
    obstacles
        .iter()
        .find(|o| matches!(o.kind, BodyKind::Free { .. }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid of 0.02 m cells, `depth` metres of water at rest pressure (all cells below
    /// `depth` fluid, hydrostatic pressure in the projection's units for a step of `dt`).
    fn hydrostatic(depth: f32, dt: f32) -> MacGrid {
        let mut grid = MacGrid::new(52, 52, 0.02);
        let (h, g) = (grid.cell_size, 9.81);
        for j in 1..51 {
            for i in 1..51 {
                let c = grid.index(i, j);
                let y = (j as f32 + 0.5) * h;
                if y < depth + h {
                    grid.cell_type[c] = CellType::Fluid;
                    // p·dt/(ρ·h) with p = ρ·g·(surface − y).
                    grid.pressure[c] = g * (depth + h - y) * dt / h;
                }
            }
        }
        grid
    }

    #[test]
    fn submerged_disk_feels_archimedes_force() {
        let dt = 0.01;
        let grid = hydrostatic(0.8, dt);
        let mut disk = Obstacle::free(Vec2::new(0.5, 0.4), 0.1, 500.0);
        let mut solid = grid.clone();
        solid.mark_solid_circle(disk.position, disk.radius, Vec2::ZERO);
        let cells = solid.solid.iter().filter(|&&s| s).count() - 2 * (52 + 50);
        let (impulse, wet) = pressure_impulse(&grid, &disk);
        // The staircase displaces `cells·h²` of water: its weight over dt, upwards.
        let displaced = cells as f32 * 0.02 * 0.02;
        let expected = WATER_DENSITY * displaced * 9.81 * dt;
        assert!(impulse.x.abs() < 1e-4 * expected, "{impulse}");
        assert!(
            (impulse.y / expected - 1.0).abs() < 0.01,
            "{} vs {expected}",
            impulse.y
        );
        assert_eq!(wet, 1.0);
        // Half the density of water: it accelerates upwards at g·(ρ_w/ρ_b − 1)·m/(m + m_a).
        couple(
            &grid,
            std::slice::from_mut(&mut disk),
            Vec2::new(0.0, -9.81),
            dt,
        );
        assert!(disk.velocity.y > 0.0);
    }

    #[test]
    fn body_dropped_onto_a_thin_wall_stops_on_it() {
        let grid = MacGrid::new(52, 52, 0.02);
        let mut walls = Walls::new(52, 52, 0.02);
        walls.fill_box(Vec2::new(0.1, 0.5), Vec2::new(0.9, 0.52), true); // one row of cells
        assert_eq!(walls.count, 40);
        let mut body = [Obstacle::free(Vec2::new(0.5, 0.7), 0.05, 3000.0)];
        body[0].velocity = Vec2::new(0.0, -30.0); // 0.5 m in one 1/60 s step: past the wall
        advance(&mut body, &grid, &walls, 1.0 / 60.0);
        assert!(
            (body[0].position.y - 0.57).abs() < 1e-3,
            "{}",
            body[0].position
        );
        assert!(body[0].velocity.y.abs() < 1e-6);
    }

    #[test]
    fn colliding_bodies_share_momentum_and_part() {
        let grid = MacGrid::new(52, 52, 0.02);
        let walls = Walls::new(52, 52, 0.02);
        let mut bodies = [
            Obstacle::free(Vec2::new(0.4, 0.5), 0.05, 1000.0),
            Obstacle::free(Vec2::new(0.6, 0.5), 0.05, 1000.0),
        ];
        bodies[0].velocity = Vec2::new(2.0, 0.0);
        for _ in 0..10 {
            advance(&mut bodies, &grid, &walls, 1.0 / 60.0);
        }
        let momentum = bodies[0].velocity + bodies[1].velocity;
        assert!(
            (momentum - Vec2::new(2.0, 0.0)).length() < 1e-4,
            "{momentum}"
        );
        assert!(bodies[0].position.distance(bodies[1].position) >= 0.1 - 1e-4);
        assert!((bodies[0].velocity.x - bodies[1].velocity.x).abs() < 1e-4);
    }
}
