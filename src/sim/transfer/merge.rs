//! Merging the chunks' splats into the grid: each face's sums over the chunks whose band covers
//! it, in chunk order, divided by the summed weight.
//!
//! Written per stretch of faces that the same chunks cover, so that a stretch stays in cache
//! while its chunks are added and every vector is written once, FLIP's reference (`u_prev`,
//! `v_prev`) included. Both components run at once on the pool, each cut into a fixed number of
//! face ranges: a face's sum is the same whoever computes it, so the cut changes no bit.

use super::ChunkSplat;
use crate::sim::MacGrid;
use crate::sim::cpu::avx2_twins;
use crate::sim::parallel::{CHUNKS, Executor, Job, chunk_bounds, split_at_bounds};

/// The chunks' face sums, added into the grid in chunk order and divided by their weights; the
/// result is also FLIP's reference (`u_prev`, `v_prev`).
///
/// Written per stretch of faces that the same chunks cover (the chunks' bands cut each vector
/// into at most `2·CHUNKS + 1` stretches), so that a stretch's sums stay in cache while the
/// chunks are added, and the vectors are written once instead of cleared, summed, divided and
/// copied in four passes. Each face still starts from zero and adds its chunks in chunk order, so
/// the sums are the same bits.
pub(super) fn merge_velocities(grid: &mut MacGrid, chunks: &[ChunkSplat], exec: &impl Executor) {
    let nx = grid.nx;
    let bands: Vec<(usize, usize)> = chunks
        .iter()
        .map(|acc| {
            assert_eq!(acc.u.len(), acc.v.len());
            (acc.row0 * nx, acc.u.len())
        })
        .collect();
    let u: Vec<&[[f32; 2]]> = chunks.iter().map(|acc| &acc.u[..]).collect();
    let v: Vec<&[[f32; 2]]> = chunks.iter().map(|acc| &acc.v[..]).collect();
    // Both components at once, each cut into the chunks' ranges of faces; a face's sum never
    // depends on the cut.
    let (bands, u, v) = (&bands, &u, &v);
    let mut jobs: Vec<Job> = Vec::with_capacity(2 * CHUNKS);
    for (out, weight, prev, sums) in [
        (&mut grid.u, &mut grid.u_weight, &mut grid.u_prev, u),
        (&mut grid.v, &mut grid.v_weight, &mut grid.v_prev, v),
    ] {
        let n = out.len();
        assert!(weight.len() == n && prev.len() == n);
        assert!(
            bands.iter().all(|&(at, len)| at + len <= n),
            "a chunk's band leaves the grid"
        );
        let bounds: Vec<usize> = if n < PARALLEL_FACES {
            vec![0, n]
        } else {
            chunk_bounds(n).to_vec()
        };
        let pieces = split_at_bounds(out, &bounds)
            .into_iter()
            .zip(split_at_bounds(weight, &bounds))
            .zip(split_at_bounds(prev, &bounds));
        for (k, ((o, w), p)) in pieces.enumerate() {
            let start = bounds[k];
            jobs.push(Box::new(move || {
                merge_component(o, w, p, start, bands, sums)
            }));
        }
    }
    exec.run(jobs);
}

/// Face vectors shorter than this are merged in one piece.
const PARALLEL_FACES: usize = 16_384;

/// [`merge_velocities`] for faces `start..start + out.len()` of one face vector: `sums[k]` is
/// chunk `k`'s `(Σ w·u, Σ w)` from face `bands[k].0` on.
fn merge_component(
    out: &mut [f32],
    weight: &mut [f32],
    prev: &mut [f32],
    start: usize,
    bands: &[(usize, usize)],
    sums: &[&[[f32; 2]]],
) {
    let n = out.len();
    let end = start + n;
    assert!(weight.len() == n && prev.len() == n && bands.len() == sums.len());
    // The stretches: where any band starts or ends inside this range.
    let mut cuts = vec![start, end];
    for (&(at, len), s) in bands.iter().zip(sums) {
        assert!(s.len() == len, "a chunk's sums do not match its band");
        cuts.extend([at, at + len].into_iter().filter(|&c| start < c && c < end));
    }
    cuts.sort_unstable();
    cuts.dedup();
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (o, wt, pr) = (
            &mut out[a - start..b - start],
            &mut weight[a - start..b - start],
            &mut prev[a - start..b - start],
        );
        let mut first = true;
        for (&(at, len), s) in bands.iter().zip(sums) {
            if at <= a && b <= at + len {
                add_sums(o, wt, &s[a - at..b - at], first);
                first = false;
            }
        }
        if first {
            o.fill(0.0);
            wt.fill(0.0);
        }
        divide_by_weights(o, wt, pr);
    }
}

/// `out += s[0]`, `weight += s[1]`, face by face; the `first` chunk is added to zero instead
/// (`0 + x`, not `x`: the same bits as adding it to a cleared vector, zero's sign included).
#[inline(always)]
fn add_sums_body(out: &mut [f32], weight: &mut [f32], s: &[[f32; 2]], first: bool) {
    let n = out.len();
    let (weight, s) = (&mut weight[..n], &s[..n]);
    if first {
        for i in 0..n {
            out[i] = 0.0 + s[i][0];
            weight[i] = 0.0 + s[i][1];
        }
    } else {
        for i in 0..n {
            out[i] += s[i][0];
            weight[i] += s[i][1];
        }
    }
}

/// `out /= weight` where the weight is positive, and `prev ← out`.
#[inline(always)]
fn divide_by_weights_body(out: &mut [f32], weight: &[f32], prev: &mut [f32]) {
    let n = out.len();
    let (weight, prev) = (&weight[..n], &mut prev[..n]);
    for i in 0..n {
        let w = weight[i];
        let u = if w > 0.0 { out[i] / w } else { out[i] };
        out[i] = u;
        prev[i] = u;
    }
}

avx2_twins! {
    /// [`add_sums_body`], eight faces at a time where the CPU has AVX2.
    fn add_sums / add_sums_avx2 =
        add_sums_body(out: &mut [f32], weight: &mut [f32], s: &[[f32; 2]], first: bool);

    /// [`divide_by_weights_body`], eight faces at a time where the CPU has AVX2.
    fn divide_by_weights / divide_by_weights_avx2 =
        divide_by_weights_body(out: &mut [f32], weight: &[f32], prev: &mut [f32]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::parallel::{ScopedThreads, Serial};

    #[test]
    fn merging_bands_in_stretches_gives_the_bits_of_clear_add_and_divide() {
        // A small grid (one piece) and one long enough to be cut into ranges, on one thread and
        // on several.
        for (nx, ny, scale) in [(13, 40, 1), (131, 200, 5)] {
            merge_case(nx, ny, scale, &Serial);
            merge_case(nx, ny, scale, &ScopedThreads);
        }
    }

    fn merge_case(nx: usize, ny: usize, scale: usize, exec: &impl Executor) {
        let mut grid = MacGrid::new(nx, ny, 0.1);
        let n = grid.u.len();
        // Bands that overlap, nest, leave rows uncovered and touch the grid's ends; sums with
        // zero weights and negative zeros among them.
        let rows = [(0, 6), (4, 9), (5, 7), (12, 20), (20, 28), (30, 40)];
        let chunks: Vec<ChunkSplat> = rows
            .iter()
            .enumerate()
            .map(|(k, &(r0, r1))| {
                let (r0, r1) = (r0 * scale, r1 * scale);
                let len = ((r1 - r0) * nx).min(n - r0 * nx);
                let sums = |salt: usize| -> Vec<[f32; 2]> {
                    (0..len)
                        .map(|i| match (i * 7 + k * 3 + salt) % 5 {
                            0 => [-0.0, 0.0],
                            1 => [0.0, 0.0],
                            m => [(i as f32 - 9.0) * 0.37 * m as f32, 0.1 * m as f32],
                        })
                        .collect()
                };
                ChunkSplat {
                    row0: r0,
                    u: sums(0),
                    v: sums(1),
                    ..Default::default()
                }
            })
            .collect();
        // The reference: clear, add in chunk order, divide where weighted, copy.
        let naive = |pick: fn(&ChunkSplat) -> &Vec<[f32; 2]>| {
            let (mut out, mut w) = (vec![0.0f32; n], vec![0.0f32; n]);
            for acc in &chunks {
                for (i, s) in pick(acc).iter().enumerate() {
                    out[acc.row0 * nx + i] += s[0];
                    w[acc.row0 * nx + i] += s[1];
                }
            }
            for (o, &w) in out.iter_mut().zip(&w) {
                if w > 0.0 {
                    *o /= w;
                }
            }
            out.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
        };
        grid.u_prev.fill(7.0);
        grid.u.fill(3.0);
        merge_velocities(&mut grid, &chunks, exec);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
        assert_eq!(bits(&grid.u), naive(|a| &a.u), "{nx}×{ny}");
        assert_eq!(bits(&grid.v), naive(|a| &a.v), "{nx}×{ny}");
        assert_eq!(
            bits(&grid.u_prev),
            bits(&grid.u),
            "FLIP's reference is the merged field"
        );
        assert_eq!(bits(&grid.v_prev), bits(&grid.v));
        assert!(grid.u.iter().any(|&u| u != 0.0), "nothing merged");
    }
}
