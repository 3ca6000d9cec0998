//! The particle hash: a uniform grid whose cells list the particles inside them, and the sort
//! that reorders the particles into its cell order.
//!
//! Separation ([`super::separation`]) finds its neighbours here, as Müller's Ten Minute Physics
//! #18 does: cells of 2.2·r, filled by a counting sort. Every sub-step that separates, and the
//! first of each step, the particles are also *reordered* into hash-cell order
//! ([`sort_particles`]): neighbours then sit next to each other in memory, each band of hash rows
//! is one contiguous range of particles, and every later stage reads the grid in row order.
//!
//! # In parallel, with the same result
//! The counting sort is stable: within a cell the particles keep their order. Its output, ordered
//! by (cell, index), is therefore the same however the particles are cut into parts, which lets
//! [`ParticleHash::build_on`] spread it over the threads (a parallel radix sort of one digit,
//! Blelloch 1990 and Zagha & Blelloch 1991): each part counts its particles into its own
//! histogram; the histograms become start offsets, part after part within each cell and cell
//! after cell, by ranges of cells on every thread; each part then places its particles from its
//! own offsets. The permutation of the particle data that follows is a gather in ranges of the
//! output. Either way the particles come out bit for bit in the order of one thread.
//!
//! There are more hash cells than particles (166,000 against 107,000 at res 200), so each
//! part's histogram is as large as the grid. The particles were sorted a sub-step ago, so a
//! part's particles still cover only about its share of the cells: each part notes the range
//! it touched, the offsets visit only those ranges, and each part clears only its range
//! afterwards (the histograms are zero between builds, so nothing is cleared up front).
//!
//! It is for the 16-core machine, where a serial sort of 2.9 ms a step at res 200 (8.2 ms at
//! res 300) would by itself take most of the 4 ms budget: there, cut into 16 parts, it took
//! 2.2 ms (4.0 at res 300; 2026-12-21). On the 2-core VM its passes are bound by memory traffic,
//! and the gain is smaller and comes and goes with the VM's spells: 2.26 → 1.85 ms a step at
//! res 200 in two interleaved pairs on 2026-12-21, nothing measurable on 2026-12-16 and -17.

use super::parallel::{CHUNKS, Executor, Job, split_at_bounds};
use glam::{Mat2, Vec2};

/// Particles from which [`ParticleHash::build_on`] and [`sort_particles`] split the work: below,
/// a pool's start-up costs more than a pass over the particles.
pub const PARALLEL_SORT_PARTICLES: usize = 16_384;

/// A uniform grid over the tank whose cells list the particles inside them (counting sort).
#[derive(Clone, Debug, Default)]
pub struct ParticleHash {
    spacing: f32,
    inv_spacing: f32,
    pub(super) nx: usize,
    pub(super) ny: usize,
    /// `cell_start[c]..cell_start[c + 1]` indexes `sorted` for the particles of cell `c`.
    pub(super) cell_start: Vec<u32>,
    /// Particle indices, grouped by cell.
    pub(super) sorted: Vec<u32>,
    /// The hash cell of each particle when the hash was built; read only while the particles
    /// are not reordered (`!ordered`), since [`sort_particles`] does not permute it.
    pub(super) cell_of: Vec<u32>,
    /// Whether the particles have been reordered so that `sorted` is the identity.
    pub(super) ordered: bool,
    /// Per part of a parallel build, a histogram over the cells, then that part's next slot in
    /// each cell (`parts × cells`); all zero between builds.
    part_counts: Vec<u32>,
    scratch_pos: Vec<Vec2>,
    scratch_vel: Vec<Vec2>,
    scratch_extra: Vec<Vec2>,
    scratch_mat: Vec<Mat2>,
}

/// The hash cell of `p`: row-major index, clamped to the grid (a NaN lands in cell 0 of its
/// axis). Written with float clamps, which give the truncation of an integer clamp exactly
/// (truncation is monotone, and `nx − 1` is exact in `f32`), so that it vectorises.
#[inline(always)]
fn cell_index(p: Vec2, inv: f32, max_i: f32, max_j: f32, nx: usize) -> usize {
    let i = (p.x * inv).max(0.0).min(max_i) as usize;
    let j = (p.y * inv).max(0.0).min(max_j) as usize;
    i + j * nx
}

impl ParticleHash {
    /// A hash over `[0, size]` with cells of `spacing` metres.
    pub fn new(size: Vec2, spacing: f32) -> Self {
        let nx = (size.x / spacing).floor() as usize + 1;
        let ny = (size.y / spacing).floor() as usize + 1;
        Self {
            spacing,
            inv_spacing: 1.0 / spacing,
            nx,
            ny,
            cell_start: vec![0; nx * ny + 1],
            ..Default::default()
        }
    }

    /// Cell size in metres.
    pub fn spacing(&self) -> f32 {
        self.spacing
    }

    #[cfg(test)]
    fn cell_coords(&self, p: Vec2) -> (usize, usize) {
        let c = self.cell(p);
        (c % self.nx, c / self.nx)
    }

    #[inline]
    fn cell(&self, p: Vec2) -> usize {
        let (mi, mj) = ((self.nx - 1) as f32, (self.ny - 1) as f32);
        cell_index(p, self.inv_spacing, mi, mj, self.nx)
    }

    /// Sorts the particle indices into cells by counting sort on the calling thread: O(n +
    /// cells), no allocation once the buffers have grown to the particle count.
    pub fn build(&mut self, positions: &[Vec2]) {
        let n = positions.len();
        self.ordered = false;
        self.cell_start.fill(0);
        self.cell_of.resize(n, 0);
        self.sorted.resize(n, 0);
        let (inv, nx) = (self.inv_spacing, self.nx);
        let (mi, mj) = ((self.nx - 1) as f32, (self.ny - 1) as f32);
        for (c, &p) in self.cell_of.iter_mut().zip(positions) {
            *c = cell_index(p, inv, mi, mj, nx) as u32;
        }
        for &c in &self.cell_of {
            self.cell_start[c as usize] += 1;
        }
        let mut running = 0u32;
        for start in self.cell_start.iter_mut() {
            running += *start;
            *start = running;
        }
        // `cell_start[c]` now holds the end of cell `c`; filling backwards turns it into the start.
        for k in (0..n).rev() {
            let c = self.cell_of[k] as usize;
            self.cell_start[c] -= 1;
            self.sorted[self.cell_start[c] as usize] = k as u32;
        }
    }

    /// [`build`](Self::build) on `exec`'s threads, with the same result (see the module doc);
    /// on one thread, or for fewer than [`PARALLEL_SORT_PARTICLES`], it is `build`.
    pub fn build_on(&mut self, positions: &[Vec2], exec: &impl Executor) {
        let n = positions.len();
        let parts = exec.threads().min(CHUNKS);
        if parts <= 1 || n < PARALLEL_SORT_PARTICLES {
            return self.build(positions);
        }
        self.ordered = false;
        let cells = self.nx * self.ny;
        self.cell_of.resize(n, 0);
        self.sorted.resize(n, 0);
        // Zero outside a build (each part clears what it used), so nothing is cleared here.
        self.part_counts.resize(parts * cells, 0);
        let (inv, nx) = (self.inv_spacing, self.nx);
        let (mi, mj) = ((self.nx - 1) as f32, (self.ny - 1) as f32);
        let bounds: Vec<usize> = (0..=parts).map(|k| n * k / parts).collect();

        // 1. Each part finds its particles' cells, counts them into its own histogram and notes
        // the cells it touched: `lo..hi`, about a `parts`-th of the tank while the particles are
        // still nearly in order.
        let mut touched = vec![(0usize, 0usize); parts];
        let jobs: Vec<Job> = split_at_bounds(&mut self.cell_of, &bounds)
            .into_iter()
            .zip(self.part_counts.chunks_mut(cells))
            .zip(touched.iter_mut())
            .enumerate()
            .map(|(k, ((cell_of, counts), touched))| {
                let mine = &positions[bounds[k]..bounds[k + 1]];
                Box::new(move || {
                    let (mut lo, mut hi) = (u32::MAX, 0);
                    for (c, &p) in cell_of.iter_mut().zip(mine) {
                        *c = cell_index(p, inv, mi, mj, nx) as u32;
                        (lo, hi) = (lo.min(*c), hi.max(*c));
                        counts[*c as usize] += 1;
                    }
                    *touched = (lo as usize, hi as usize + 1);
                }) as Job
            })
            .collect();
        exec.run(jobs);

        // 2. Offsets, by ranges of cells: each range's total, a scan over the ranges, then each
        // range turns its counts into starts (part after part within a cell).
        let ranges: Vec<usize> = (0..=parts).map(|r| cells * r / parts).collect();
        let clip = |k: usize, r: &std::ops::Range<usize>| {
            let (lo, hi) = touched[k];
            lo.max(r.start)..hi.min(r.end).max(lo.max(r.start))
        };
        let mut totals = vec![0u32; parts];
        {
            let counts = &self.part_counts;
            let jobs: Vec<Job> = totals
                .iter_mut()
                .enumerate()
                .map(|(r, total)| {
                    let range = ranges[r]..ranges[r + 1];
                    Box::new(move || {
                        *total = (0..parts)
                            .map(|k| {
                                let own = clip(k, &range);
                                counts[k * cells..][own].iter().sum::<u32>()
                            })
                            .sum();
                    }) as Job
                })
                .collect();
            exec.run(jobs);
        }
        let mut base = 0u32;
        for t in totals.iter_mut() {
            (*t, base) = (base, base + *t);
        }
        debug_assert_eq!(base as usize, n);
        // Each part's row of counts, cut at the same cell ranges, regrouped by range.
        let mut by_range: Vec<Vec<&mut [u32]>> = (0..parts).map(|_| Vec::new()).collect();
        for row in self.part_counts.chunks_mut(cells) {
            for (r, piece) in split_at_bounds(row, &ranges).into_iter().enumerate() {
                by_range[r].push(piece);
            }
        }
        let jobs: Vec<Job> = split_at_bounds(&mut self.cell_start[..cells], &ranges)
            .into_iter()
            .zip(by_range)
            .zip(totals)
            .enumerate()
            .map(|(r, ((starts, mut rows), base))| {
                let range = ranges[r]..ranges[r + 1];
                // The parts that touched this range, and where (relative to the range).
                let own: Vec<_> = (0..parts)
                    .map(|k| clip(k, &range))
                    .map(|c| c.start - range.start..c.end - range.start)
                    .collect();
                Box::new(move || {
                    // The range cut where a part's cells begin or end, so that within a
                    // segment the same parts count and no cell tests which ones do.
                    // A part that touched none of the range has an empty clip, possibly past it.
                    let mut cuts: Vec<usize> = own
                        .iter()
                        .filter(|o| !o.is_empty())
                        .flat_map(|o| [o.start, o.end])
                        .collect();
                    cuts.extend([0, starts.len()]);
                    cuts.sort_unstable();
                    cuts.dedup();
                    let mut running = base;
                    for w in cuts.windows(2) {
                        let (a, b) = (w[0], w[1]);
                        let mut active: Vec<&mut [u32]> = rows
                            .iter_mut()
                            .zip(&own)
                            .filter(|(_, o)| o.start <= a && a < o.end)
                            .map(|(row, _)| &mut row[a..b])
                            .collect();
                        let starts = &mut starts[a..b];
                        match &mut active[..] {
                            [] => starts.fill(running),
                            [row] => {
                                for (start, slot) in starts.iter_mut().zip(row.iter_mut()) {
                                    *start = running;
                                    (*slot, running) = (running, running + *slot);
                                }
                            }
                            rows => {
                                for (c, start) in starts.iter_mut().enumerate() {
                                    *start = running;
                                    for row in rows.iter_mut() {
                                        (row[c], running) = (running, running + row[c]);
                                    }
                                }
                            }
                        }
                    }
                }) as Job
            })
            .collect();
        exec.run(jobs);
        self.cell_start[cells] = n as u32;

        // 3. Each part places its particles, in order, from its own starts, then clears the
        // cells it touched for the next build.
        let sorted = SharedU32(self.sorted.as_mut_ptr());
        let cell_of = &self.cell_of;
        let jobs: Vec<Job> = self
            .part_counts
            .chunks_mut(cells)
            .zip(touched)
            .enumerate()
            .map(|(k, (next, (lo, hi)))| {
                let range = bounds[k]..bounds[k + 1];
                Box::new(move || {
                    for i in range {
                        let slot = &mut next[cell_of[i] as usize];
                        // Never taken; it keeps the write below sound should a count be wrong.
                        assert!((*slot as usize) < n, "hash slot out of range");
                        // SAFETY: in bounds (checked above). The starts of step 2 give every
                        // (part, cell) its own run of slots, as long as that part's count in
                        // that cell, so each slot of `sorted` is written exactly once, by one
                        // part, while no one reads it.
                        unsafe { *sorted.ptr().add(*slot as usize) = i as u32 };
                        *slot += 1;
                    }
                    next[lo..hi.max(lo)].fill(0);
                }) as Job
            })
            .collect();
        exec.run(jobs);
    }

    /// Particle indices grouped by hash cell, in cell order.
    pub fn sorted_indices(&self) -> &[u32] {
        &self.sorted
    }

    /// Calls `f(j)` for every particle `j` in the 3×3 hash cells around cell `cell`.
    #[inline]
    pub(super) fn for_each_near_cell(&self, cell: usize, mut f: impl FnMut(usize)) {
        let (ci, cj) = (cell % self.nx, cell / self.nx);
        for j in cj.saturating_sub(1)..(cj + 2).min(self.ny) {
            let row = j * self.nx;
            let lo = self.cell_start[row + ci.saturating_sub(1)] as usize;
            let hi = self.cell_start[row + (ci + 2).min(self.nx)] as usize;
            for &k in &self.sorted[lo..hi] {
                f(k as usize);
            }
        }
    }

    /// Calls `f(j)` for every particle `j` in the 3×3 hash cells around `p`.
    #[inline]
    pub fn for_each_near(&self, p: Vec2, f: impl FnMut(usize)) {
        self.for_each_near_cell(self.cell(p), f);
    }

    /// First particle (in sorted order) of hash row `row`; `row == ny` gives the count.
    #[inline]
    pub(super) fn row_start(&self, row: usize) -> usize {
        self.cell_start[(row * self.nx).min(self.nx * self.ny)] as usize
    }
}

/// The slots of `sorted` that a parallel build's parts write through a raw pointer.
#[derive(Clone, Copy)]
struct SharedU32(*mut u32);

// SAFETY: the parts write disjoint slots (see step 3 of `build_on`), and nothing reads `sorted`
// until `exec.run` has returned.
unsafe impl Send for SharedU32 {}
unsafe impl Sync for SharedU32 {}

impl SharedU32 {
    /// The start of `sorted` (a method, so closures capture the whole wrapper).
    fn ptr(self) -> *mut u32 {
        self.0
    }
}

/// Builds the hash and reorders the particles into hash-cell order, so that neighbours are
/// neighbours in memory; both on `exec`'s threads. Afterwards the hash indexes the reordered
/// particles directly. `affine` and `extra` (the kept start positions, when there are any) are
/// permuted alongside if they have one entry per particle.
pub fn sort_particles(
    hash: &mut ParticleHash,
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
    extra: &mut [Vec2],
    exec: &impl Executor,
) {
    hash.build_on(positions, exec);
    let n = positions.len();
    let with_extra = extra.len() == n;
    let with_affine = affine.len() == n;
    let ParticleHash {
        sorted,
        scratch_pos,
        scratch_vel,
        scratch_extra,
        scratch_mat,
        ..
    } = hash;
    scratch_pos.resize(n, Vec2::ZERO);
    scratch_vel.resize(n, Vec2::ZERO);
    scratch_extra.resize(if with_extra { n } else { 0 }, Vec2::ZERO);
    scratch_mat.resize(if with_affine { n } else { 0 }, Mat2::ZERO);
    let parts = if n < PARALLEL_SORT_PARTICLES {
        1
    } else {
        exec.threads().clamp(1, CHUNKS)
    };
    let bounds: Vec<usize> = (0..=parts).map(|k| n * k / parts).collect();
    let cut = |len: usize| -> Vec<usize> { bounds.iter().map(|&b| b.min(len)).collect() };
    let (extra_cut, affine_cut) = (cut(scratch_extra.len()), cut(scratch_mat.len()));

    // Gather into the scratch arrays, by ranges of the output.
    {
        let (pos, vel, ext, aff) = (&*positions, &*velocities, &*extra, &*affine);
        let jobs: Vec<Job> = split_at_bounds(scratch_pos, &bounds)
            .into_iter()
            .zip(split_at_bounds(scratch_vel, &bounds))
            .zip(split_at_bounds(scratch_extra, &extra_cut))
            .zip(split_at_bounds(scratch_mat, &affine_cut))
            .zip(bounds.windows(2).map(|w| &sorted[w[0]..w[1]]))
            .map(|((((sp, sv), se), sm), idx)| {
                Box::new(move || {
                    for ((p, v), &k) in sp.iter_mut().zip(sv.iter_mut()).zip(idx) {
                        (*p, *v) = (pos[k as usize], vel[k as usize]);
                    }
                    for (e, &k) in se.iter_mut().zip(idx) {
                        *e = ext[k as usize];
                    }
                    for (m, &k) in sm.iter_mut().zip(idx) {
                        *m = aff[k as usize];
                    }
                }) as Job
            })
            .collect();
        exec.run(jobs);
    }
    // Copy back, and make `sorted` the identity.
    let extra = if with_extra { extra } else { &mut [] };
    let affine = if with_affine { affine } else { &mut [] };
    let jobs: Vec<Job> = split_at_bounds(positions, &bounds)
        .into_iter()
        .zip(split_at_bounds(velocities, &bounds))
        .zip(split_at_bounds(extra, &extra_cut))
        .zip(split_at_bounds(affine, &affine_cut))
        .zip(split_at_bounds(sorted, &bounds))
        .enumerate()
        .map(|(k, ((((p, v), e), m), s))| {
            let range = bounds[k]..bounds[k + 1];
            let (sp, sv) = (&scratch_pos[range.clone()], &scratch_vel[range.clone()]);
            let se = &scratch_extra[range.start.min(scratch_extra.len())..][..e.len()];
            let sm = &scratch_mat[range.start.min(scratch_mat.len())..][..m.len()];
            Box::new(move || {
                p.copy_from_slice(sp);
                v.copy_from_slice(sv);
                e.copy_from_slice(se);
                m.copy_from_slice(sm);
                for (i, s) in s.iter_mut().enumerate() {
                    *s = (range.start + i) as u32;
                }
            }) as Job
        })
        .collect();
    exec.run(jobs);
    hash.ordered = true;
}

#[cfg(test)]
mod tests;
