//! Tests of the step's recipe: sub-step planning and its clock, separation's rate, when it sorts.

use super::*;
use crate::sim::cfl;

#[test]
fn planning_on_many_threads_finds_the_same_sub_steps_as_on_one() {
    use crate::sim::BodyKind;
    use crate::sim::parallel::{ScopedThreads, Serial};
    let state = FluidState::new((200, 100), 0.01, 0.003);
    let params = FluidParams {
        max_substeps: 100,
        ..FluidParams::default()
    };
    // 40,000 particles, so that the passes are cut into parts; three fast ones in different
    // parts, most of them near the disk and flying at it (which moves at 3 m/s itself).
    let disk = Obstacle {
        position: Vec2::new(1.0, 0.5),
        velocity: Vec2::new(0.0, -3.0),
        radius: 0.05,
        kind: BodyKind::Draggable,
    };
    let n = 40_000;
    let positions: Vec<Vec2> = (0..n)
        .map(|k| Vec2::new((k % 200) as f32 * 0.01, (k / 200) as f32 * 0.005))
        .collect();
    for fast in [[20_080, 18_120, 10_100], [5, 24_085, 14_110]] {
        let mut velocities = vec![Vec2::new(0.1, -0.2); n];
        for (m, &k) in fast.iter().enumerate() {
            // Towards the disk, at 4, 8 and 12 m/s.
            let towards = (disk.position - positions[k]).normalize_or_zero();
            velocities[k] = towards * 4.0 * (m + 1) as f32;
        }
        for dt in [1.0 / 60.0, 1.0 / 20.0] {
            let one = plan_substeps(
                &state,
                &positions,
                &velocities,
                &[disk],
                &params,
                dt,
                &Serial,
            );
            let many = plan_substeps(
                &state,
                &positions,
                &velocities,
                &[disk],
                &params,
                dt,
                &ScopedThreads,
            );
            assert_eq!(one, many, "{fast:?} at dt {dt}");
            // The same as the one-pass rules of `cfl`, and the disk is what decides.
            let fastest = velocities.iter().map(|v| v.length()).fold(0.0, f32::max);
            let closing = cfl::obstacle_substeps(
                &[disk],
                &positions,
                &velocities,
                fastest,
                dt,
                2.0 * state.particle_radius,
                params.max_substeps,
            );
            let speed = fastest.max(3.0) + params.gravity.length() * dt;
            let h = state.grid.cell_size;
            let cells = cfl::substeps(speed, dt, h, params.max_cfl, params.max_substeps);
            assert_eq!(one, cells.max(closing));
            assert!(
                closing > cells,
                "{closing} sub-steps for the disk, {cells} for speed"
            );
        }
    }
}

/// The passes of each of `n` equal sub-steps of a step of `dt`.
fn spread(iterations: u32, dt: f32, n: u32) -> Vec<u32> {
    let mut clock = SubstepClock::new(dt);
    (0..n)
        .map(|k| {
            let sub = clock.start(n - k, 100);
            separation_passes(iterations, sub.from, sub.to)
        })
        .collect()
}

#[test]
fn separation_budget_follows_simulated_time_not_sub_steps() {
    let frame = SEPARATION_PERIOD;
    for iterations in [0, 1, 2, 3, 7] {
        for n in 1..=10 {
            let passes = spread(iterations, frame, n);
            // A 60 Hz step runs exactly the count, however it is cut, at most one pass
            // more per sub-step than an even share.
            assert_eq!(
                passes.iter().sum::<u32>(),
                iterations,
                "{iterations} over {n}"
            );
            assert!(
                passes.iter().all(|&p| p <= iterations.div_ceil(n)),
                "{passes:?}"
            );
        }
    }
    assert_eq!(spread(2, frame, 3), [1, 1, 0]);
    // A 1/10 s step in 10 sub-steps owes six frames' worth: 12 passes.
    assert_eq!(spread(2, 0.1, 10).iter().sum::<u32>(), 12);
    // A 1/120 s step owes half a frame: one pass (rounded up, never zero).
    assert_eq!(spread(2, frame / 2.0, 1), [1]);
    assert_eq!(spread(1, frame / 4.0, 1), [1]);
}

#[test]
fn first_sub_step_always_sorts_and_separating_ones_do() {
    let params = FluidParams::default();
    let mut clock = SubstepClock::new(SEPARATION_PERIOD);
    let subs: Vec<Substep> = (0..3).map(|k| clock.start(3 - k, 10)).collect();
    let sorts: Vec<bool> = subs.iter().map(|s| sorts_in_substep(&params, s)).collect();
    assert_eq!(sorts, [true, true, false]);
    let off = FluidParams {
        separation_iterations: 0,
        ..params
    };
    let sorts: Vec<bool> = subs.iter().map(|s| sorts_in_substep(&off, s)).collect();
    assert_eq!(sorts, [true, false, false]);
}

#[test]
fn a_step_replanned_mid_way_covers_its_time_and_never_shrinks_its_plan() {
    let dt = 1.0 / 60.0;
    let mut clock = SubstepClock::new(dt);
    // Planned as two; after the first the plan wants five for the rest; then one.
    let mut subs = vec![clock.start(2, 10)];
    subs.push(clock.start(5, 10));
    while !clock.done() {
        subs.push(clock.start(1, 10));
    }
    assert_eq!(subs.len(), 6);
    assert!((subs[0].dt - dt / 2.0).abs() < 1e-9);
    assert!(subs[1..].iter().all(|s| (s.dt - dt / 10.0).abs() < 1e-7));
    let total: f32 = subs.iter().map(|s| s.dt).sum();
    assert!((total - dt).abs() < 1e-7, "{total}");
    assert!(subs.windows(2).all(|w| w[0].to == w[1].from));
    // The cap holds: never more than max_substeps in one step.
    let mut capped = SubstepClock::new(dt);
    let mut n = 0;
    while !capped.done() {
        capped.start(50, 4);
        n += 1;
    }
    assert_eq!(n, 4);
    assert_eq!(capped.remaining, 0.0);
}

#[test]
fn every_kind_of_non_finite_coordinate_is_counted_wherever_it_sits() {
    use crate::sim::parallel::{ScopedThreads, Serial};
    // Finite extremes stay: the largest float, the smallest subnormal, minus zero.
    let extremes = [f32::MAX, f32::MIN, f32::from_bits(1), -0.0];
    let n = 20_000;
    let fresh = || {
        let p: Vec<Vec2> = (0..n)
            .map(|k| Vec2::new(k as f32 * 1e-3, extremes[k % 4]))
            .collect();
        (p, vec![Vec2::new(0.5, extremes[3]); n])
    };
    let (mut p, mut v) = fresh();
    assert_eq!(count_non_finite(&mut p, &mut v, &Serial), 0);
    assert!(all_particles_finite(&p, &v));
    // A NaN, an infinity of either sign, in either coordinate of either vector, at the start,
    // the end and inside the chunks (of 2,500), on one thread and on several.
    for bad in [f32::NAN, -f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        for at in [0, 1, 2_499, 9_999, n - 1] {
            for field in 0..4 {
                let (mut p, mut v) = fresh();
                match field {
                    0 => p[at].x = bad,
                    1 => p[at].y = bad,
                    2 => v[at].x = bad,
                    _ => v[at].y = bad,
                }
                assert!(!all_particles_finite(&p, &v));
                assert_eq!(
                    count_non_finite(&mut p, &mut v, &Serial),
                    1,
                    "{bad} at {at}"
                );
                assert_eq!(count_non_finite(&mut p, &mut v, &ScopedThreads), 1);
                let (mut pv, mut vv, mut a) = (p.clone(), v.clone(), vec![Mat2::ZERO; n]);
                assert_eq!(cull(&mut pv, &mut vv, &mut a), 1);
                assert_eq!((pv.len(), vv.len(), a.len()), (n - 1, n - 1, n - 1));
            }
        }
    }
    // Two in one particle are one particle; two particles are two.
    let (mut p, mut v) = fresh();
    p[5] = Vec2::NAN;
    v[5].x = f32::INFINITY;
    v[6].y = f32::NAN;
    assert_eq!(count_non_finite(&mut p, &mut v, &Serial), 2);
}
