//! Tests of the solid boundaries: obstacles and tank walls on particles, and the untouched groups skipped.

use super::*;

#[test]
fn particle_inside_obstacle_moves_to_surface_with_its_normal_velocity() {
    let tank = Tank {
        min: Vec2::ZERO,
        max: Vec2::splat(10.0),
        wall: 0.1,
    };
    let o = Obstacle {
        position: Vec2::splat(5.0),
        velocity: Vec2::new(2.0, 0.0),
        radius: 1.0,
        kind: BodyKind::Draggable,
    };
    let mut p = [Vec2::new(5.5, 5.0)];
    let mut v = [Vec2::new(0.0, 1.0)];
    let leaks = collide_particles(
        &mut p,
        &mut v,
        SubstepMotion::default(),
        &[o],
        &[o],
        (&Walls::default(), true),
        tank,
        0.1,
        false,
    );
    // It did not move (dt = 0), so it crossed nothing: the push-out is an ordinary contact.
    assert_eq!(leaks.total(), 0);
    assert!((p[0].distance(o.position) - 1.1).abs() < 1e-5);
    assert!((v[0] - Vec2::new(2.0, 1.0)).length() < 1e-6, "v = {}", v[0]);
    assert!(!is_leak(p[0], &[o], &Walls::default(), tank));
}

#[test]
fn walls_clamp_and_stop_motion_only_without_a_grid() {
    let tank = Tank {
        min: Vec2::ZERO,
        max: Vec2::ONE,
        wall: 0.1,
    };
    for stop in [true, false] {
        let mut p = [Vec2::new(-0.2, 1.5)];
        let mut v = [Vec2::new(-3.0, 2.0)];
        let leaks = collide_particles(
            &mut p,
            &mut v,
            SubstepMotion::default(),
            &[],
            &[],
            (&Walls::default(), true),
            tank,
            0.0,
            stop,
        );
        assert_eq!(
            leaks.escaped, 1,
            "through the 0.1 m walls, before correction"
        );
        assert_eq!(leaks.unresolved, 0);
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

#[test]
fn skipping_untouched_groups_of_eight_changes_no_particle_and_no_count() {
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};
    let tank = Tank {
        min: Vec2::splat(0.1),
        max: Vec2::new(3.9, 1.9),
        wall: 0.1,
    };
    // A fast obstacle (the sub-step plan would cut this step; here the paths cross it), a
    // resting one, and particles everywhere: in the water, against the walls, out of the
    // tank, inside and across the disks, and some not finite.
    let disks = [
        Obstacle {
            position: Vec2::new(1.0, 1.0),
            velocity: Vec2::new(30.0, -5.0),
            radius: 0.2,
            kind: BodyKind::Draggable,
        },
        Obstacle::at_rest(Vec2::new(3.0, 0.5), 0.3),
    ];
    let mut rng = StdRng::seed_from_u64(11);
    let n = 20_000;
    let mut positions: Vec<Vec2> = (0..n)
        .map(|_| match rng.random_range(0..20) {
            0 => Vec2::new(rng.random_range(-0.5..4.5), rng.random_range(-0.5..2.5)),
            1 => Vec2::new(0.1, rng.random_range(0.1..1.9)),
            2 => Vec2::new(f32::NAN, 1.0),
            _ => Vec2::new(rng.random_range(0.1..3.9), rng.random_range(0.1..1.9)),
        })
        .collect();
    // Kept in runs, as the sorted particles are, so that whole groups are quiet.
    positions.sort_by(|a, b| a.x.total_cmp(&b.x));
    let velocities: Vec<Vec2> = (0..n)
        .map(|k| match k % 97 {
            0 => Vec2::new(f32::INFINITY, 0.0),
            _ => Vec2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)),
        })
        .collect();
    let kept: Vec<Vec2> = positions
        .iter()
        .zip(&velocities)
        .map(|(p, v)| *p - *v * 0.01)
        .collect();
    for start in [&[][..], &kept[..]] {
        let motion = SubstepMotion {
            dt: 0.01,
            dv: Vec2::new(0.0, -0.1),
            start,
            escape: 0.1,
        };
        let run = |skip: bool| {
            let (mut p, mut v) = (positions.clone(), velocities.clone());
            let count = collide_particles_with(
                &mut p,
                &mut v,
                motion,
                (&disks, &disks),
                (&Walls::default(), true),
                tank,
                0.01,
                false,
                skip,
            );
            (p, v, count)
        };
        let (slow, fast) = (run(false), run(crate::sim::cpu::has_avx2()));
        assert!(slow.2.total() > 0, "the scene has faults to count");
        assert_eq!(slow.2, fast.2);
        let bits = |x: &[Vec2]| {
            x.iter()
                .map(|p| (p.x.to_bits(), p.y.to_bits()))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&slow.0), bits(&fast.0));
        assert_eq!(bits(&slow.1), bits(&fast.1));
        if crate::sim::cpu::has_avx2() {
            let reach = untouched::Reach {
                motion: &motion,
                detect: &disks,
                obstacles: &disks,
                tank,
                radius: 0.01,
            };
            let quiet = (0..n / 8)
                .filter(|g| untouched::all_eight(&positions, &velocities, 8 * g, reach))
                .count();
            assert!(
                quiet > n / 8 / 4 && quiet < n / 8,
                "{quiet} of {} groups quiet",
                n / 8
            );
        }
    }
}
