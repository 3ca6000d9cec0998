//! Tests of the particle hash: neighbour lists, the sort's permutation and its parallel passes.

use super::super::parallel::{Serial, Threads};
use super::*;

fn scattered(n: usize) -> Vec<Vec2> {
    (0..n)
        .map(|k| Vec2::new((k * 37 % 101) as f32 * 0.01, (k * 53 % 97) as f32 * 0.01))
        .collect()
}

#[test]
fn counting_sort_groups_every_particle_once() {
    let positions = scattered(500);
    let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.05);
    hash.build(&positions);
    let mut seen = hash.sorted_indices().to_vec();
    seen.sort_unstable();
    assert_eq!(seen, (0..500).collect::<Vec<u32>>());
    // Every particle within one spacing of a query point is visited.
    let q = Vec2::new(0.5, 0.5);
    let mut near = Vec::new();
    hash.for_each_near(q, |k| near.push(k));
    for (k, p) in positions.iter().enumerate() {
        if p.distance(q) < 0.05 {
            assert!(near.contains(&k), "particle {k} at {p} missed");
        }
    }
}

#[test]
fn sorting_permutes_particles_into_cell_order_and_keeps_pairs_together() {
    let mut p = scattered(400);
    let mut v: Vec<Vec2> = p.iter().map(|p| *p * 2.0).collect();
    let mut a = vec![Mat2::IDENTITY; 400];
    let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.05);
    sort_particles(&mut hash, &mut p, &mut v, &mut a, &mut [], &Serial);
    assert!(
        p.iter().zip(&v).all(|(p, v)| *v == *p * 2.0),
        "velocities no longer match positions"
    );
    let cells: Vec<(usize, usize)> = p
        .iter()
        .map(|&q| hash.cell_coords(q))
        .map(|(i, j)| (j, i))
        .collect();
    assert!(
        cells.windows(2).all(|w| w[0] <= w[1]),
        "not in row-major cell order"
    );
}

/// Particles clumped the way a tank's are (many in few cells, some outside the grid, one
/// NaN), enough of them to take the parallel path.
fn clumped(n: usize) -> Vec<Vec2> {
    let mut seed = 99u32;
    let mut next = || {
        seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (seed >> 8) as f32 / (1u32 << 24) as f32
    };
    let mut p: Vec<Vec2> = (0..n)
        .map(|k| {
            let (x, y) = (next(), next());
            match k % 7 {
                0 => Vec2::new(1.5 * x - 0.25, 1.5 * y - 0.25),
                _ => Vec2::new(0.3 + 0.1 * x * x, 0.2 * y),
            }
        })
        .collect();
    p[n / 3] = Vec2::new(f32::NAN, 0.5);
    p
}

#[test]
fn parallel_build_gives_the_serial_order_for_any_thread_count() {
    let positions = clumped(3 * PARALLEL_SORT_PARTICLES + 5);
    // The same particles a sub-step later: most stay in their cell, some move far.
    let moved: Vec<Vec2> = positions
        .iter()
        .enumerate()
        .map(|(k, &p)| match k % 11 {
            0 => Vec2::new(1.0 - p.y, p.x),
            _ => p + Vec2::new(0.004, -0.007),
        })
        .collect();
    let serial = |p: &[Vec2]| {
        let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.022);
        hash.build(p);
        hash
    };
    // The particles as a sort leaves them: each part touches only its own stretch of cells.
    let in_order: Vec<Vec2> = serial(&positions)
        .sorted
        .iter()
        .map(|&k| positions[k as usize])
        .collect();
    for threads in [2, 3, 8, 16] {
        let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.022);
        // One after another on one hash: each build must find its histograms cleared.
        for p in [&positions, &moved, &in_order] {
            let want = serial(p);
            hash.build_on(p, &Threads(threads));
            assert_eq!(hash.sorted, want.sorted, "{threads} threads: order");
            assert_eq!(hash.cell_start, want.cell_start, "{threads} threads");
            assert_eq!(hash.cell_of, want.cell_of, "{threads} threads");
        }
        assert!(
            hash.part_counts.iter().all(|&c| c == 0),
            "histograms left set"
        );
    }
    // Stable: within a cell, indices rise.
    let one = serial(&positions);
    for c in 0..one.nx * one.ny {
        let run = &one.sorted[one.cell_start[c] as usize..one.cell_start[c + 1] as usize];
        assert!(run.windows(2).all(|w| w[0] < w[1]), "cell {c}: {run:?}");
    }
}

/// A sorted set of particle data: positions, velocities, affine matrices, extras, and the
/// hash's `sorted` and `ordered`.
struct Sorted {
    p: Vec<Vec2>,
    v: Vec<Vec2>,
    a: Vec<Mat2>,
    e: Vec<Vec2>,
    sorted: Vec<u32>,
    ordered: bool,
}

/// `start` with numbered velocities, matrices and extras, sorted on `exec`.
fn sort_numbered(start: &[Vec2], exec: &impl Executor) -> Sorted {
    let n = start.len();
    let mut p = start.to_vec();
    let mut v: Vec<Vec2> = (0..n).map(|k| Vec2::new(k as f32, -(k as f32))).collect();
    let mut a: Vec<Mat2> = (0..n)
        .map(|k| Mat2::from_diagonal(Vec2::splat(k as f32)))
        .collect();
    let mut e: Vec<Vec2> = (0..n).map(|k| Vec2::splat(0.5 * k as f32)).collect();
    let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.022);
    sort_particles(&mut hash, &mut p, &mut v, &mut a, &mut e, exec);
    Sorted {
        p,
        v,
        a,
        e,
        sorted: hash.sorted,
        ordered: hash.ordered,
    }
}

/// Positions as bits (a NaN compares unequal to itself).
fn bits(p: &[Vec2]) -> Vec<(u32, u32)> {
    p.iter().map(|q| (q.x.to_bits(), q.y.to_bits())).collect()
}

#[test]
fn parallel_sort_permutes_every_array_as_one_thread_does() {
    let n = 2 * PARALLEL_SORT_PARTICLES + 3;
    let start = clumped(n);
    let serial = sort_numbered(&start, &Serial);
    let threaded = sort_numbered(&start, &Threads(3));
    assert_eq!(bits(&serial.p), bits(&threaded.p));
    assert_eq!(serial.v, threaded.v);
    assert_eq!(serial.a, threaded.a);
    assert_eq!(serial.e, threaded.e);
    assert_eq!(serial.sorted, (0..n as u32).collect::<Vec<_>>());
    assert_eq!(threaded.sorted, serial.sorted);
    assert!(serial.ordered && threaded.ordered);
    // Every particle's data travelled together: velocity k belongs with extra k.
    assert!(
        threaded
            .v
            .iter()
            .zip(&threaded.e)
            .all(|(v, e)| v.x == 2.0 * e.x)
    );
    assert!(
        threaded
            .a
            .iter()
            .zip(&threaded.e)
            .all(|(a, e)| a.x_axis.x == 2.0 * e.x)
    );
    // And without the optional arrays, only positions and velocities move.
    let mut p = start.clone();
    let mut v: Vec<Vec2> = (0..n).map(|k| Vec2::new(k as f32, -(k as f32))).collect();
    let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.022);
    sort_particles(&mut hash, &mut p, &mut v, &mut [], &mut [], &Threads(2));
    assert_eq!(bits(&p), bits(&serial.p));
    assert_eq!(v, serial.v);
}
