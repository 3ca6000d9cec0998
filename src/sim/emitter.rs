//! Adding and removing water: what the sandbox's right button does.
//!
//! New particles are laid on the same hexagonal packing as the scenes, nearest the cursor first,
//! so a burst of `count` particles forms a round blob at rest density; points inside an obstacle
//! or outside the tank are skipped, and a small jitter breaks the lattice's symmetry.

use super::{Obstacle, Tank, Walls};
use glam::Vec2;
use rand::{Rng, RngExt};

/// Up to `count` positions around `center` at hexagonal spacing for particles of `radius`,
/// inside `tank`, outside every obstacle and out of the user's walls. Fewer come back only if
/// the tank has no room.
pub fn spawn_blob(
    center: Vec2,
    count: usize,
    radius: f32,
    tank: Tank,
    (obstacles, walls): (&[Obstacle], &Walls),
    rng: &mut impl Rng,
) -> Vec<Vec2> {
    if count == 0 || radius <= 0.0 || !center.is_finite() {
        return Vec::new();
    }
    let (dx, dy) = (2.0 * radius, 3f32.sqrt() * radius);
    let free = |p: Vec2| {
        tank.contains(p)
            && !walls.contains(p)
            && obstacles
                .iter()
                .all(|o| p.distance(o.position) >= o.radius + radius)
    };
    // Rings of lattice rows grow until enough free points are found or the tank is covered.
    let span = (tank.max - tank.min).max_element();
    let mut extent = ((count as f32 * dx * dy).sqrt() * 0.7).max(dx);
    loop {
        let rows = (extent / dy).ceil() as i64;
        let cols = (extent / dx).ceil() as i64 + 1;
        let mut points: Vec<Vec2> = (-rows..=rows)
            .flat_map(|j| {
                (-cols..=cols).map(move |i| {
                    let offset = if j.rem_euclid(2) == 1 { radius } else { 0.0 };
                    center + Vec2::new(i as f32 * dx + offset, j as f32 * dy)
                })
            })
            .filter(|&p| free(p))
            .collect();
        if points.len() >= count || extent > 2.0 * span {
            points.sort_by(|a, b| {
                a.distance_squared(center)
                    .total_cmp(&b.distance_squared(center))
            });
            points.truncate(count);
            let jitter = 0.05 * radius;
            for p in &mut points {
                let j = Vec2::new(
                    rng.random_range(-jitter..jitter),
                    rng.random_range(-jitter..jitter),
                );
                *p = (*p + j).clamp(tank.min, tank.max);
            }
            return points;
        }
        extent *= 1.5;
    }
}

/// Indices of the particles within `radius` of `center`, highest first (so they can be removed
/// by swap-remove without disturbing the rest of the list).
pub fn particles_within(positions: &[Vec2], center: Vec2, radius: f32) -> Vec<usize> {
    let r2 = radius * radius;
    let mut hits: Vec<usize> = (0..positions.len())
        .filter(|&k| positions[k].distance_squared(center) <= r2)
        .collect();
    hits.reverse();
    hits
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    #[test]
    fn blob_has_the_requested_count_inside_the_tank_and_outside_obstacles() {
        let tank = Tank {
            min: Vec2::splat(0.1),
            max: Vec2::splat(2.0),
            wall: 0.1,
        };
        let obstacle = Obstacle::at_rest(Vec2::new(0.5, 0.5), 0.2);
        let mut rng = StdRng::seed_from_u64(7);
        let blob = spawn_blob(
            Vec2::new(0.3, 0.5),
            500,
            0.01,
            tank,
            (&[obstacle], &Walls::default()),
            &mut rng,
        );
        assert_eq!(blob.len(), 500);
        assert!(blob.iter().all(|&p| tank.contains(p)));
        assert!(blob.iter().all(|p| p.distance(obstacle.position) >= 0.2));
        // Close to rest spacing: no two particles nearly on top of each other.
        let min = blob
            .iter()
            .enumerate()
            .flat_map(|(a, p)| blob[a + 1..].iter().map(move |q| p.distance(*q)))
            .fold(f32::MAX, f32::min);
        assert!(min > 0.015, "closest pair {min}");
    }

    #[test]
    fn a_full_tank_gives_what_fits() {
        let tank = Tank {
            min: Vec2::ZERO,
            max: Vec2::splat(0.1),
            wall: 0.1,
        };
        let mut rng = StdRng::seed_from_u64(1);
        let blob = spawn_blob(
            Vec2::splat(0.05),
            10_000,
            0.01,
            tank,
            (&[], &Walls::default()),
            &mut rng,
        );
        assert!(blob.len() < 10_000 && blob.len() > 20, "{}", blob.len());
    }

    #[test]
    fn erase_finds_particles_under_the_cursor() {
        let positions = vec![Vec2::ZERO, Vec2::new(1.0, 0.0), Vec2::new(0.05, 0.0)];
        assert_eq!(particles_within(&positions, Vec2::ZERO, 0.1), vec![2, 0]);
    }
}
