//! Particle separation: pushing overlapping particles apart.
//!
//! FLIP particles drift into clumps and leave gaps, which the grid cannot see below its
//! resolution. Müller's Ten Minute Physics #18 (`pushParticlesApart`) fixes this with a few
//! Gauss–Seidel passes that move every pair closer than one particle diameter apart by half the
//! overlap each. The neighbour search is the particle hash ([`super::particle_hash`]), a uniform
//! grid of cell size 2.2·r built by counting sort.
//!
//! The particles are reordered into hash-cell order before separation
//! ([`super::particle_hash::sort_particles`]), so each band of hash rows is one contiguous range
//! of particles. That lets separation run bands in parallel: a particle only touches particles one hash row away, so bands at least two rows
//! high that are not adjacent never share a particle (even bands first, then odd ones).

use super::parallel::{Executor, Job};
use super::particle_hash::ParticleHash;
use glam::Vec2;

/// Lanes of the pair kernel: candidates are tested four at a time, branch-free.
const LANES: usize = 4;

/// Pushes `pa` and every particle of `others` closer than `min_dist` apart by half their
/// overlap each; returns how far `pa` moves (applied by the caller).
///
/// Each push is computed from `pa` as it was on entry (its own moves are summed, not applied
/// one by one), so the candidates are independent: no branch on the overlap test, whose
/// outcome is a coin toss in packed water, and no chain of square roots and divisions through
/// `pa`. A perf profile of the earlier pair-by-pair loop put 25 ns on each candidate, most of it
/// mispredicted branches and that dependency chain. Four candidates go through one SSE register
/// straight from the particle array (every x86-64 has SSE2); elsewhere the same arithmetic runs
/// lane by lane, in the same order, with the same result.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn push_from(pa: Vec2, others: &mut [Vec2], min_dist: f32) -> Vec2 {
    use std::arch::x86_64::*;
    let n = others.len();
    let ptr = others.as_mut_ptr() as *mut f32;
    // SAFETY: SSE and SSE2 are part of the x86-64 baseline. Every load and store below stays
    // inside `others`: full groups touch 8 floats at `ptr + 2k`, `k + 4 <= n`; the last group
    // touches only its `n - k` particles, and missing lanes are filled from `pa` in registers.
    unsafe {
        let (px0, py0) = (_mm_set1_ps(pa.x), _mm_set1_ps(pa.y));
        let pair = _mm_unpacklo_ps(px0, py0); // (x, y, x, y) of pa: a missing lane
        let min = _mm_set1_ps(min_dist);
        let min2 = _mm_mul_ps(min, min);
        let (half, one, zero) = (_mm_set1_ps(0.5), _mm_set1_ps(1.0), _mm_setzero_ps());
        let (mut ax, mut ay) = (zero, zero);
        let mut k = 0;
        while k < n {
            let left = n - k;
            let at = ptr.add(2 * k);
            let lo = if left >= 2 {
                _mm_loadu_ps(at)
            } else {
                let one_pair = _mm_castsi128_ps(_mm_loadl_epi64(at as *const __m128i));
                _mm_movelh_ps(one_pair, pair)
            };
            let hi = if left >= 4 {
                _mm_loadu_ps(at.add(4))
            } else if left == 3 {
                let one_pair = _mm_castsi128_ps(_mm_loadl_epi64(at.add(4) as *const __m128i));
                _mm_movelh_ps(one_pair, pair)
            } else {
                pair
            };
            let xs = _mm_shuffle_ps::<0b10_00_10_00>(lo, hi);
            let ys = _mm_shuffle_ps::<0b11_01_11_01>(lo, hi);
            let dx = _mm_sub_ps(xs, px0);
            let dy = _mm_sub_ps(ys, py0);
            let d2 = _mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy));
            let q = _mm_mul_ps(half, _mm_sub_ps(_mm_div_ps(min, _mm_sqrt_ps(d2)), one));
            let hit = _mm_and_ps(_mm_cmplt_ps(d2, min2), _mm_cmpgt_ps(d2, zero));
            let s = _mm_and_ps(hit, q);
            let (mx, my) = (_mm_mul_ps(dx, s), _mm_mul_ps(dy, s));
            ax = _mm_sub_ps(ax, mx);
            ay = _mm_sub_ps(ay, my);
            let (nx, ny) = (_mm_add_ps(xs, mx), _mm_add_ps(ys, my));
            let (nlo, nhi) = (_mm_unpacklo_ps(nx, ny), _mm_unpackhi_ps(nx, ny));
            if left >= 2 {
                _mm_storeu_ps(at, nlo);
            } else {
                _mm_storel_epi64(at as *mut __m128i, _mm_castps_si128(nlo));
            }
            if left >= 4 {
                _mm_storeu_ps(at.add(4), nhi);
            } else if left == 3 {
                _mm_storel_epi64(at.add(4) as *mut __m128i, _mm_castps_si128(nhi));
            }
            k += LANES;
        }
        let (mut x, mut y) = ([0.0f32; LANES], [0.0f32; LANES]);
        _mm_storeu_ps(x.as_mut_ptr(), ax);
        _mm_storeu_ps(y.as_mut_ptr(), ay);
        Vec2::new((x[0] + x[1]) + (x[2] + x[3]), (y[0] + y[1]) + (y[2] + y[3]))
    }
}

/// The portable twin of the SSE kernel above: the same operations in the same order.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn push_from(pa: Vec2, others: &mut [Vec2], min_dist: f32) -> Vec2 {
    let min2 = min_dist * min_dist;
    let (mut ax, mut ay) = ([0.0f32; LANES], [0.0f32; LANES]);
    for (k, pb) in others.iter_mut().enumerate() {
        let lane = k % LANES;
        let (dx, dy) = (pb.x - pa.x, pb.y - pa.y);
        let d2 = dx * dx + dy * dy;
        let q = 0.5 * (min_dist / d2.sqrt() - 1.0);
        let s = if d2 < min2 && d2 > 0.0 { q } else { 0.0 };
        let (mx, my) = (dx * s, dy * s);
        ax[lane] -= mx;
        ay[lane] -= my;
        *pb = Vec2::new(pb.x + mx, pb.y + my);
    }
    Vec2::new(
        (ax[0] + ax[1]) + (ax[2] + ax[3]),
        (ay[0] + ay[1]) + (ay[2] + ay[3]),
    )
}

/// Pushes apart the pairs among `positions[..]` (a contiguous run of hash-ordered particles
/// starting at global index `base`) whose first particle lies in `own`.
///
/// In hash order the 3×3 neighbourhood of a cell is three contiguous index ranges, one per hash
/// row. Each pair is handled once, by its lower index: the row below holds only lower indices and
/// is skipped, the particle's own row is scanned from the next index, the row above in full.
/// Particles are visited in order and each sees the moves of those before it (Gauss–Seidel over
/// particles, as Müller's #18 does).
fn separate_range(
    hash: &ParticleHash,
    positions: &mut [Vec2],
    base: usize,
    rows: std::ops::Range<usize>,
    min_dist: f32,
) {
    let nx = hash.nx;
    // Cell by cell: the neighbour ranges are the same for every particle of a cell.
    for cj in rows {
        let row = cj * nx;
        let above = (cj + 1 < hash.ny).then(|| (cj + 1) * nx);
        for ci in 0..nx {
            let (first, end) = (
                hash.cell_start[row + ci] as usize,
                hash.cell_start[row + ci + 1] as usize,
            );
            if first == end {
                continue;
            }
            let (i0, i1) = (ci.saturating_sub(1), (ci + 2).min(nx));
            let same_row_end = hash.cell_start[row + i1] as usize - base;
            let up = above.map_or(0..0, |r| {
                hash.cell_start[r + i0] as usize - base..hash.cell_start[r + i1] as usize - base
            });
            for la in first - base..end - base {
                let pa = positions[la];
                let mut moved = push_from(pa, &mut positions[la + 1..same_row_end], min_dist);
                moved += push_from(pa, &mut positions[up.clone()], min_dist);
                positions[la] = pa + moved;
            }
        }
    }
}

/// Pushes every pair of particles closer than `min_dist` apart, `iterations` times. `min_dist`
/// is the particle diameter times
/// [`FluidParams::separation_distance`](super::FluidParams::separation_distance), at most the
/// diameter, which the hash cells of 2.2·r cover.
///
/// Expects `hash` built for these positions; if [`sort_particles`](super::particle_hash::sort_particles) reordered them, bands of
/// hash rows run on `exec` in two phases, otherwise one serial sweep in hash order.
pub fn separate_particles(
    hash: &mut ParticleHash,
    positions: &mut [Vec2],
    min_dist: f32,
    iterations: u32,
    exec: &impl Executor,
) {
    if iterations == 0 || positions.len() < 2 {
        return;
    }
    if hash.sorted.len() != positions.len() {
        hash.build(positions);
    }
    if !hash.ordered {
        // Unsorted particles: a plain Gauss–Seidel sweep in hash order.
        let min_dist2 = min_dist * min_dist;
        for _ in 0..iterations {
            for s in 0..hash.sorted.len() {
                let a = hash.sorted[s] as usize;
                hash.for_each_near_cell(hash.cell_of[a] as usize, |b| {
                    let d = positions[b] - positions[a];
                    let d2 = d.length_squared();
                    if b == a || d2 >= min_dist2 || d2 == 0.0 {
                        return;
                    }
                    let dist = d2.sqrt();
                    let push = d * (0.5 * (min_dist - dist) / dist);
                    positions[a] -= push;
                    positions[b] += push;
                });
            }
        }
        return;
    }
    // Bands of at least two hash rows, cut where the particles are; they depend on the
    // particles, not on the threads.
    let cuts = band_cuts(hash, BANDS);
    let bands = cuts.len() - 1;
    let hash = &*hash;
    for _ in 0..iterations {
        for parity in 0..2 {
            let mut rest: &mut [Vec2] = positions;
            let mut consumed = 0;
            let mut jobs: Vec<Job> = Vec::new();
            for b in (parity..bands).step_by(2) {
                let (r0, r1) = (cuts[b], cuts[b + 1]);
                // The band's own particles, and one row either side that it may push.
                let lo = hash.row_start(r0.saturating_sub(1));
                let hi = hash.row_start((r1 + 1).min(hash.ny));
                let own = r0..r1;
                let (_, tail) = std::mem::take(&mut rest).split_at_mut(lo - consumed);
                let (mine, tail) = tail.split_at_mut(hi - lo);
                rest = tail;
                consumed = hi;
                jobs.push(Box::new(move || {
                    separate_range(hash, mine, lo, own, min_dist)
                }));
            }
            exec.run(jobs);
        }
    }
}

/// Bands that [`separate_particles`] cuts the hash rows into, at most: eight a phase.
const BANDS: usize = 16;

/// The first hash row of each of at most `bands` bands and, last, `hash.ny`: bands of at least
/// two rows that hold about equal shares of the particles.
///
/// Cut at equal heights, the bands above the water held no particles, so in the tank about
/// half of each phase's jobs were empty and separation ran on half the threads. A band ends at
/// the first row where the particles so far reach its share of the total, once it is two rows
/// high (the phases need that: a band's job also pushes the rows either side of it); a last
/// band lower than two rows joins the one before. The cut depends only on the particles'
/// places in the hash, so every executor sees the same bands and gives the same bits.
fn band_cuts(hash: &ParticleHash, bands: usize) -> Vec<usize> {
    let (ny, n) = (hash.ny, hash.row_start(hash.ny));
    let mut cuts = vec![0];
    let mut band = 1;
    for row in 1..ny {
        let start = cuts[cuts.len() - 1];
        // Particles in rows `0..row`, against the share the bands so far should hold.
        if band < bands && row - start >= 2 && hash.row_start(row) * bands >= band * n {
            cuts.push(row);
            band += 1;
        }
    }
    if ny - cuts[cuts.len() - 1] < 2 && cuts.len() > 1 {
        cuts.pop();
    }
    cuts.push(ny);
    cuts
}

#[cfg(test)]
mod tests {
    use super::super::parallel::{ScopedThreads, Serial};
    use super::super::particle_hash::sort_particles;
    use super::*;
    use glam::Mat2;

    #[test]
    fn overlapping_pair_ends_one_diameter_apart() {
        let mut positions = vec![Vec2::new(0.5, 0.5), Vec2::new(0.51, 0.5)];
        let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.022);
        hash.build(&positions);
        separate_particles(&mut hash, &mut positions, 0.02, 1, &Serial);
        let d = positions[0].distance(positions[1]);
        assert!((d - 0.02).abs() < 1e-6, "distance {d}");
        // The centre of mass does not move.
        assert!(((positions[0] + positions[1]) * 0.5 - Vec2::new(0.505, 0.5)).length() < 1e-6);
    }

    #[test]
    fn a_looser_distance_leaves_touching_pairs_alone_and_pushes_closer_ones_to_it() {
        // Radius 0.01: a pair 0.019 apart overlaps one diameter (0.02) but not 0.9 of it.
        let pair = |gap: f32| vec![Vec2::new(0.5, 0.5), Vec2::new(0.5 + gap, 0.5)];
        let run = |mut p: Vec<Vec2>, min_dist: f32| {
            let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.022);
            hash.build(&p);
            separate_particles(&mut hash, &mut p, min_dist, 1, &Serial);
            p[0].distance(p[1])
        };
        assert!((run(pair(0.019), 0.018) - 0.019).abs() < 1e-6);
        assert!((run(pair(0.019), 0.02) - 0.02).abs() < 1e-6);
        assert!((run(pair(0.01), 0.018) - 0.018).abs() < 1e-6);
    }

    /// 1500 pseudo-random points in the unit square.
    fn scatter() -> Vec<Vec2> {
        let mut seed = 12345u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32
        };
        (0..1500)
            .map(|_| Vec2::new(0.05 + 0.9 * next(), 0.05 + 0.9 * next()))
            .collect()
    }

    #[test]
    fn banded_separation_is_the_same_on_any_executor_and_removes_overlap() {
        let run = |threads: bool| {
            let mut p = scatter();
            let mut v = vec![Vec2::ZERO; p.len()];
            let mut a = vec![Mat2::ZERO; p.len()];
            let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.022);
            sort_particles(&mut hash, &mut p, &mut v, &mut a, &mut [], &Serial);
            if threads {
                separate_particles(&mut hash, &mut p, 0.02, 4, &ScopedThreads);
            } else {
                separate_particles(&mut hash, &mut p, 0.02, 4, &Serial);
            }
            p
        };
        let (serial, threaded) = (run(false), run(true));
        assert_eq!(serial, threaded);
        // Scattered particles of 2 cm diameter at about half packing: four passes remove most of
        // the overlap.
        let overlap = |p: &[Vec2]| {
            let mut total = 0.0;
            for (k, a) in p.iter().enumerate() {
                for b in &p[k + 1..] {
                    total += (0.02 - a.distance(*b)).max(0.0);
                }
            }
            total
        };
        let start = scatter();
        let (before, after) = (overlap(&start), overlap(&serial));
        assert!(after < 0.2 * before, "overlap {before} → {after}");
    }

    #[test]
    fn bands_hold_equal_shares_of_the_water_not_of_the_rows() {
        // Water in the bottom 40% of a 1 m tank (50 of 125 hash rows), a few drops near the top.
        let mut p: Vec<Vec2> = (0..6000)
            .map(|k| {
                Vec2::new(
                    0.01 + 0.98 * (k % 100) as f32 / 100.0,
                    0.4 * (k / 100) as f32 / 60.0,
                )
            })
            .collect();
        p.extend([Vec2::new(0.5, 0.9), Vec2::new(0.2, 0.95)]);
        let mut v = vec![Vec2::ZERO; p.len()];
        let mut a = vec![Mat2::ZERO; p.len()];
        let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.008);
        sort_particles(&mut hash, &mut p, &mut v, &mut a, &mut [], &Serial);
        let cuts = band_cuts(&hash, BANDS);
        assert_eq!((cuts[0], *cuts.last().unwrap()), (0, hash.ny));
        let bands = cuts.len() - 1;
        assert!((BANDS - 1..=BANDS).contains(&bands), "{cuts:?}");
        assert!(cuts.windows(2).all(|w| w[1] - w[0] >= 2), "{cuts:?}");
        // Every band but the last (which holds the air above) has its share of the particles,
        // give or take the rows a band must span; equal heights would put the water in seven
        // of them.
        let (n, share) = (p.len(), p.len() / BANDS);
        let held = |w: &[usize]| hash.row_start(w[1]) - hash.row_start(w[0]);
        let row = 200; // more particles than one hash row holds here (120)
        for w in cuts.windows(2).take(cuts.len() - 2) {
            assert!(held(w).abs_diff(share) <= row, "{w:?}: {} of {n}", held(w));
        }
        let top = cuts[cuts.len() - 2];
        assert!(
            (44..50).contains(&top),
            "the last band holds the water's top and the air: {cuts:?}"
        );
        // Tiny hashes: one band of every row, or bands of two.
        for ny_rows in [1.0f32, 2.0, 3.0, 5.0] {
            let mut hash = ParticleHash::new(Vec2::new(1.0, 0.022 * ny_rows - 0.001), 0.022);
            let mut q = vec![Vec2::new(0.5, 0.01); 8];
            let (mut v, mut a) = (vec![Vec2::ZERO; 8], vec![Mat2::ZERO; 8]);
            sort_particles(&mut hash, &mut q, &mut v, &mut a, &mut [], &Serial);
            let cuts = band_cuts(&hash, BANDS);
            assert_eq!((cuts[0], *cuts.last().unwrap()), (0, hash.ny));
            assert!(
                hash.ny < 2 || cuts.windows(2).all(|w| w[1] - w[0] >= 2),
                "{cuts:?}"
            );
        }
    }

    #[test]
    fn particles_in_the_top_and_bottom_hash_rows_are_separated() {
        let mut p = vec![
            Vec2::new(0.5, 0.999),
            Vec2::new(0.505, 0.999),
            Vec2::new(0.5, 0.001),
            Vec2::new(0.505, 0.001),
        ];
        let mut v = vec![Vec2::ZERO; 4];
        let mut a = vec![Mat2::ZERO; 4];
        let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.022);
        sort_particles(&mut hash, &mut p, &mut v, &mut a, &mut [], &Serial);
        separate_particles(&mut hash, &mut p, 0.02, 1, &ScopedThreads);
        assert!((p[0].distance(p[1]) - 0.02).abs() < 1e-5, "{:?}", p);
        assert!((p[2].distance(p[3]) - 0.02).abs() < 1e-5, "{:?}", p);
    }
}
