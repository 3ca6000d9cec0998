//! Smoothing: red-black Gauss–Seidel half-sweeps and the residual, row by row.
//!
//! The half-sweeps run in pairs ([`sweep_pair`]): row `j` of one colour, then row `j − 1` of the
//! other, so that a pair reads the level's vectors once, not twice, and starts one batch of jobs
//! instead of two (one core: `project` 8.18 → 7.90 ms a step at res 200, four interleaved pairs;
//! the same bits).
//!
//! Each row is swept densely over its *span*, from its first fluid cell to its last, instead of
//! through a list of cell indices: the loads are contiguous, so where the CPU has AVX2 eight
//! cells go through one register (the binary targets baseline x86-64, so the kernel is chosen at
//! run time, as the transfers' kernels are). Cells of the span that are not fluid have
//! `inv_diag = 0` and `b = 0`, so the update leaves them at zero. A half-sweep changes only cells
//! of its colour: it stores whole blocks of eight, the other colour's cells written back as they
//! were loaded, except in the first and last row of a band of rows that runs beside other bands:
//! there it stores only its colour (masked stores), so it never writes a cell another band's job
//! reads. The masked 256-bit store
//! is microcoded on AMD's cores: with it the smoother was store-bound, and whole-block stores cut
//! the res-200 tank's `project` stage by about 1.5 ms a step (of 11.7).
//!
//! Both kernels perform the same operations in the same order as the portable loops and use no
//! fused multiply-add, so results are bit-identical on any CPU and any number of threads. A
//! microbenchmark at res 200 (36,000 fluid cells, one core) put the index-list sweep at 3.5 ns a
//! cell and the residual at 4.6 ns; swept densely they take 0.8 and 0.6 ns.

use super::{Level, PIECES};
use crate::sim::parallel::{Executor, Job, SharedMut, split_from};
use crate::sim::pressure::CutRow;

/// Span cells (summed over a level's rows) before a kernel is cut into row bands for a task
/// pool: below this a dense pass takes a few tens of microseconds, less than handing it out.
pub(super) const PARALLEL_SPAN: usize = 262_144;

/// The same for an executor whose batches start within a microsecond
/// ([`Executor::fine_grained`]): a half-sweep over this many cells takes about 10 µs.
pub(super) const FINE_GRAINED_SPAN: usize = 16_384;

/// Which kernels run, and when they go to the executor.
#[derive(Clone, Copy, Debug)]
pub(super) struct Kernels {
    /// Whether the AVX2 kernels run (only where the CPU has AVX2).
    avx2: bool,
    /// Span cells from which a kernel is cut into row bands.
    parallel_span: usize,
}

impl Kernels {
    /// The fastest this CPU offers, parallel from [`PARALLEL_SPAN`] (or [`FINE_GRAINED_SPAN`]
    /// on a fine-grained executor).
    pub(super) fn best(exec: &impl Executor) -> Self {
        Self {
            avx2: crate::sim::cpu::has_avx2(),
            parallel_span: split_from(exec, PARALLEL_SPAN, FINE_GRAINED_SPAN),
        }
    }
}

/// Whether [`for_rows`] hands `level`'s rows to the executor.
pub(super) fn parallel(level: &Level, exec: &impl Executor, kernels: Kernels) -> bool {
    level.span_cells >= kernels.parallel_span && exec.threads() > 1
}

/// Runs `row(j, shared)` for every row with a span, in bands of rows on `exec` when the level
/// is big; `shared` says whether another band's job may read row `j` meanwhile (the first and
/// last row of a band, when the bands run in parallel).
pub(super) fn for_rows(
    spans: &[[u32; 2]],
    parallel: bool,
    exec: &impl Executor,
    row: impl Fn(usize, bool) + Sync,
) {
    let ny = spans.len();
    if !parallel {
        (1..ny - 1).for_each(|j| row(j, false));
        return;
    }
    let row = &row;
    let jobs: Vec<Job> = bands_of(spans, exec)
        .map(|(j0, j1)| {
            Box::new(move || (j0..j1).for_each(|j| row(j, j == j0 || j + 1 == j1))) as Job
        })
        .collect();
    exec.run(jobs);
}

/// One Gauss–Seidel half-sweep over the red (`(i + j)` even) or black cells, in place: the
/// reference that [`sweep_pair`] is tested against.
///
/// A cell's update reads only its four neighbours, which are of the other colour (or outside the
/// fluid, where `x` stays zero), so the cells of one colour can be updated in any order or all at
/// once with the same result.
#[cfg(test)]
pub(super) fn sweep(level: &mut Level, red: bool, exec: &impl Executor) {
    sweep_with(level, red, exec, Kernels::best(exec));
}

/// [`sweep`] with the given kernels.
#[cfg(test)]
fn sweep_with(level: &mut Level, red: bool, exec: &impl Executor, kernels: Kernels) {
    let par = parallel(level, exec, kernels);
    let half = HalfSweep::new(level, kernels);
    // Jobs write their own rows only (of one colour) and read only the other colour.
    for_rows(half.spans, par, exec, |j, shared| {
        // SAFETY: this row's job alone writes its cells of this colour; whole blocks only
        // where no other job reads the row (`shared`).
        unsafe { half.row(j, red, shared) }
    });
}

/// Two half-sweeps, the red one first if `red_first`: the same bits as
/// `sweep(red_first)` then `sweep(!red_first)`, in one pass over the rows.
///
/// Row `j − 1`'s second colour needs only rows `j − 2 ..= j` of the first, so each job updates
/// row `j` of the first colour and then row `j − 1` of the second, while those rows are still in
/// cache: the level's vectors stream through once per pair instead of twice (a half-sweep of the
/// res-200 tank's finest level reads about 1 MB, more than a core's L2), and one batch of jobs
/// starts instead of two. A band's first and last rows need the neighbouring bands' first colour,
/// so their second colour waits until every job is done and then runs on the caller (two rows a
/// band).
pub(super) fn sweep_pair(level: &mut Level, red_first: bool, exec: &impl Executor) {
    sweep_pair_with(level, red_first, exec, Kernels::best(exec));
}

/// [`sweep_pair`] with the given kernels.
fn sweep_pair_with(level: &mut Level, red_first: bool, exec: &impl Executor, kernels: Kernels) {
    let (ny, par) = (level.ny, parallel(level, exec, kernels));
    let half = HalfSweep::new(level, kernels);
    let (first, second) = (red_first, !red_first);
    let band = |j0: usize, j1: usize, shared: bool| {
        for j in j0..j1 {
            // SAFETY: rows `j0..j1` are this job's; only its first and last row are read by
            // other jobs meanwhile (`shared`), and those get only masked stores of the first
            // colour here. The second colour's rows `j0 + 1 ..= j1 − 2` read the first colour
            // of rows `j0..j1` alone, all of them this job's and already updated.
            unsafe {
                half.row(j, first, shared && (j == j0 || j + 1 == j1));
                if j >= j0 + 2 {
                    half.row(j - 1, second, false);
                }
            }
        }
    };
    // The second colour of a band's first and last rows, once every band's first colour is done.
    let finish = |j0: usize, j1: usize| {
        // SAFETY: every job has finished; the caller alone runs these rows.
        unsafe {
            half.row(j0, second, false);
            if j1 - 1 > j0 {
                half.row(j1 - 1, second, false);
            }
        }
    };
    if !par {
        // One thread: the whole level is one band.
        band(1, ny - 1, false);
        finish(1, ny - 1);
        return;
    }
    let band = &band;
    let bands: Vec<(usize, usize)> = bands_of(half.spans, exec).collect();
    let jobs: Vec<Job> = bands
        .iter()
        .map(|&(j0, j1)| Box::new(move || band(j0, j1, true)) as Job)
        .collect();
    exec.run(jobs);
    bands.iter().for_each(|&(j0, j1)| finish(j0, j1));
}

/// A level's vectors for half-sweeps of single rows.
struct HalfSweep<'a> {
    x: SharedMut,
    b: &'a [f32],
    inv: &'a [f32],
    spans: &'a [[u32; 2]],
    cut: &'a [CutRow],
    nx: usize,
    fast: bool,
    _x: std::marker::PhantomData<&'a mut [f32]>,
}

impl<'a> HalfSweep<'a> {
    fn new(level: &'a mut Level, kernels: Kernels) -> Self {
        let nx = level.nx;
        // Every span lies inside the level's solid ring, so all neighbours are in bounds.
        assert!(level.x.len() == nx * level.ny && level.b.len() == level.x.len());
        assert!(level.inv_diag.len() == level.x.len() && level.spans.len() == level.ny);
        Self {
            x: SharedMut::new(&mut level.x),
            b: &level.b,
            inv: &level.inv_diag,
            spans: &level.spans,
            cut: &level.cut,
            nx,
            fast: kernels.avx2,
            _x: std::marker::PhantomData,
        }
    }

    /// Updates row `j`'s cells of one colour. `shared`: another thread reads this row
    /// meanwhile, so only this colour's cells are stored (masked), never whole blocks.
    ///
    /// # Safety
    /// No other thread may access row `j`'s cells of this colour, or write its neighbours'
    /// cells of the other colour, during the call; where `shared` is false, no other thread
    /// may access row `j` at all.
    #[inline(always)]
    unsafe fn row(&self, j: usize, red: bool, shared: bool) {
        let nx = self.nx;
        let [lo, hi] = self.spans[j].map(|v| v as usize);
        if lo >= hi {
            return;
        }
        debug_assert!(lo >= 1 && hi < nx);
        let want = if red { 0 } else { 1 };
        // SAFETY: `1 <= lo < hi <= nx − 1` and `1 <= j < ny − 1` (the ring), so every cell and
        // neighbour touched is inside the vectors (asserted to be `nx·ny` long); the caller's
        // contract covers the other threads.
        unsafe {
            let row = Row {
                x: self.x.ptr(),
                b: self.b.as_ptr(),
                inv: self.inv.as_ptr(),
                nx,
                first: j * nx + lo,
                end: j * nx + hi,
                // Lane `k` from the span's start is of colour `want` if `(lo + j + k) % 2 == want`.
                offset: (lo + j + want) % 2,
                whole: !shared,
            };
            match () {
                #[cfg(target_arch = "x86_64")]
                () if self.fast => row.sweep_avx2(),
                () => row.sweep_from(row.first),
            }
            if !self.cut.is_empty() {
                self.redo_cut(j, want);
            }
        }
    }

    /// Updates row `j`'s cut cells ([`Level::cut`]) of colour `want` again, with their open
    /// shares: after the dense pass, which gave them the voxelised update.
    ///
    /// # Safety
    /// As [`HalfSweep::row`].
    #[inline(never)]
    unsafe fn redo_cut(&self, j: usize, want: usize) {
        let (nx, x) = (self.nx, self.x.ptr());
        let from = self.cut.partition_point(|r| (r.cell as usize) < j * nx);
        let row = self.cut[from..]
            .iter()
            .take_while(|r| (r.cell as usize) < (j + 1) * nx);
        for r in row.filter(|r| (r.cell as usize % nx + j) % 2 == want) {
            let c = r.cell as usize;
            // SAFETY: a cut cell and its neighbours are fluid cells of the level or its ring,
            // inside the vectors; the caller's contract covers the other threads (this cell is
            // of the row's colour, its neighbours of the other).
            unsafe {
                let sum = self.b[c] + r.neighbour_sum_by(|n| x.add(n).read(), nx);
                x.add(c).write(sum * r.inv_diag);
            }
        }
    }
}

/// The bands of rows that [`for_rows`] and [`sweep_pair`] hand out: `(first, end)` of each, one
/// for each of `exec`'s threads (at most [`PIECES`]), cut so that each holds about the same
/// share of the level's span cells (each row also counts [`ROW_COST`] cells, for the rows
/// without fluid).
///
/// Cut by rows alone into a fixed number of bands, the bands above the water were empty: the
/// tank's water fills the lower half of the grid, so half the jobs had nothing to do and a
/// half-sweep ran on at most half the threads. No more bands than threads, because a band's
/// first and last rows take masked stores and their second colour waits for the caller. Any cut
/// gives the same bits (a job writes only its own rows, of one colour).
fn bands_of<'a>(
    spans: &'a [[u32; 2]],
    exec: &impl Executor,
) -> impl Iterator<Item = (usize, usize)> + 'a {
    let ny = spans.len();
    let pieces = exec.threads().clamp(1, PIECES);
    let cost = |j: usize| {
        let [lo, hi] = spans[j];
        (hi - lo) as usize + ROW_COST
    };
    let total: usize = (1..ny - 1).map(cost).sum();
    let mut j = 1;
    let mut done = 0;
    (1..=pieces).map_while(move |k| {
        if j >= ny - 1 {
            return None;
        }
        let (j0, goal) = (j, total * k / pieces);
        // At least one row a band; the last band takes what is left.
        while j < ny - 1 && (j == j0 || done < goal || k == pieces) {
            done += cost(j);
            j += 1;
        }
        Some((j0, j))
    })
}

/// What a row without fluid counts for in [`bands_of`], in span cells: its loop's overhead.
const ROW_COST: usize = 8;

/// `x ← 0` on the whole level, in [`PIECES`] pieces on `exec` where the level's kernels run
/// there (the finest level's `x` is about 290 KB at res 200, cleared before every V-cycle).
pub(super) fn clear_x(level: &mut Level, exec: &impl Executor) {
    if !parallel(level, exec, Kernels::best(exec)) {
        level.x.fill(0.0);
        return;
    }
    let n = level.x.len();
    let bounds: Vec<usize> = (0..=PIECES).map(|k| k * n / PIECES).collect();
    let jobs: Vec<Job> = crate::sim::parallel::split_at_bounds(&mut level.x, &bounds)
        .into_iter()
        .map(|x| Box::new(move || x.fill(0.0)) as Job)
        .collect();
    exec.run(jobs);
}

/// `r ← b − A·x` over each row's span (zero at the span's cells that are not fluid).
pub(super) fn residual(level: &mut Level, exec: &impl Executor) {
    residual_with(level, exec, Kernels::best(exec));
}

/// [`residual`] with the given kernels.
fn residual_with(level: &mut Level, exec: &impl Executor, kernels: Kernels) {
    let nx = level.nx;
    let n = nx * level.ny;
    assert!(level.x.len() == n && level.b.len() == n && level.r.len() == n);
    assert!(level.diag.len() == n && level.inv_diag.len() == n && level.spans.len() == level.ny);
    // Jobs write their own rows of `r` only; nothing writes `x`.
    let r = SharedMut::new(&mut level.r);
    let (x, b, diag, inv, spans) = (
        &level.x[..],
        &level.b[..],
        &level.diag[..],
        &level.inv_diag[..],
        &level.spans[..],
    );
    let fast = kernels.avx2;
    let par = parallel(level, exec, kernels);
    for_rows(spans, par, exec, |j, _| {
        let [lo, hi] = spans[j].map(|v| v as usize);
        if lo >= hi {
            return;
        }
        let (first, end) = (j * nx + lo, j * nx + hi);
        // SAFETY: as in `sweep`: the span and its neighbours are inside the vectors; this row's
        // job alone writes its stretch of `r`, and nothing writes `x` during the call.
        unsafe {
            let r = r.ptr();
            let mut c = first;
            #[cfg(target_arch = "x86_64")]
            if fast {
                c = residual_avx2(
                    r,
                    x.as_ptr(),
                    b.as_ptr(),
                    diag.as_ptr(),
                    inv.as_ptr(),
                    nx,
                    c,
                    end,
                );
            }
            let _ = fast;
            while c < end {
                let s = x[c - 1] + x[c + 1] + x[c - nx] + x[c + nx];
                let v = b[c] - (diag[c] * x[c] - s);
                r.add(c).write(if inv[c] != 0.0 { v } else { 0.0 });
                c += 1;
            }
        }
    });
    // The rows obstacles cut, again with their open shares (a few hundred cells).
    let (x, b) = (&level.x, &level.b);
    for row in &level.cut {
        let c = row.cell as usize;
        level.r[c] = b[c] - (row.diag * x[c] - row.neighbour_sum(x, nx));
    }
}

/// One row of a half-sweep: cells `first..end`, of which those at an even distance from
/// `first + offset` are updated.
struct Row {
    x: *mut f32,
    b: *const f32,
    inv: *const f32,
    nx: usize,
    first: usize,
    end: usize,
    offset: usize,
    /// Whether no other thread reads this row meanwhile, so that the AVX2 kernel may store
    /// whole blocks (the other colour's cells written back as they were) instead of masked ones:
    /// a masked 256-bit store is microcoded on AMD's cores and made the kernel store-bound.
    whole: bool,
}

impl Row {
    /// The portable loop from cell `from` (a cell at the same colour phase as `first`).
    ///
    /// # Safety
    /// `from..end` and their four neighbours must be inside the vectors, and no other thread may
    /// access the updated cells or write their neighbours.
    unsafe fn sweep_from(&self, from: usize) {
        let (x, nx) = (self.x, self.nx);
        let mut c = from + self.offset;
        // SAFETY: the caller's contract.
        unsafe {
            while c < self.end {
                let sum = *self.b.add(c)
                    + x.add(c - 1).read()
                    + x.add(c + 1).read()
                    + x.add(c - nx).read()
                    + x.add(c + nx).read();
                x.add(c).write(sum * *self.inv.add(c));
                c += 2;
            }
        }
    }

    /// Eight cells at a time, then the portable loop for the rest.
    ///
    /// # Safety
    /// As [`Row::sweep_from`], and the CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn sweep_avx2(&self) {
        use std::arch::x86_64::*;
        let (x, nx) = (self.x, self.nx);
        let lanes = |k: i32| -> i32 {
            if (k as usize) % 2 == self.offset {
                -1
            } else {
                0
            }
        };
        let mask = _mm256_setr_epi32(
            lanes(0),
            lanes(1),
            lanes(2),
            lanes(3),
            lanes(4),
            lanes(5),
            lanes(6),
            lanes(7),
        );
        let mine = _mm256_castsi256_ps(mask);
        let mut c = self.first;
        // SAFETY: the caller's contract; a block reads `x[c − 1 ..= c + 8]`, inside the span's
        // neighbourhood because `c + 8 <= end`.
        //
        // Each block's left neighbours `x[c − 1 ..]` are loaded before the previous block's
        // store, so no load waits on a store it overlaps (a store-forwarding stall that made
        // this loop no faster than the portable one). The early load can only see a stale value
        // in a lane of this colour, and such lanes feed only lanes the blend or mask discards: an
        // updated cell's neighbours are all of the other colour. A whole-block store writes the
        // other colour's cells with the values just loaded, which nothing changes in a
        // half-sweep.
        unsafe {
            let mut left = _mm256_setzero_ps();
            if c + 8 <= self.end {
                left = _mm256_loadu_ps(x.add(c - 1));
            }
            while c + 8 <= self.end {
                let mut sum = _mm256_loadu_ps(self.b.add(c));
                sum = _mm256_add_ps(sum, left);
                sum = _mm256_add_ps(sum, _mm256_loadu_ps(x.add(c + 1)));
                sum = _mm256_add_ps(sum, _mm256_loadu_ps(x.add(c - nx)));
                sum = _mm256_add_ps(sum, _mm256_loadu_ps(x.add(c + nx)));
                let v = _mm256_mul_ps(sum, _mm256_loadu_ps(self.inv.add(c)));
                let kept = if self.whole {
                    _mm256_loadu_ps(x.add(c))
                } else {
                    v
                };
                if c + 16 <= self.end {
                    left = _mm256_loadu_ps(x.add(c + 7));
                }
                if self.whole {
                    _mm256_storeu_ps(x.add(c), _mm256_blendv_ps(kept, v, mine));
                } else {
                    _mm256_maskstore_ps(x.add(c), mask, v);
                }
                c += 8;
            }
            // Eight is even, so `c` keeps the colour phase of `first`.
            self.sweep_from(c);
        }
    }
}

/// The residual of cells `first..` in blocks of eight; returns where the portable loop goes on.
///
/// # Safety
/// The cells up to the returned index and their four neighbours must be inside the vectors, no
/// other thread may access those cells of `r`, and the CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(
    clippy::too_many_arguments,
    reason = "the level's vectors and the row's bounds"
)]
unsafe fn residual_avx2(
    r: *mut f32,
    x: *const f32,
    b: *const f32,
    diag: *const f32,
    inv: *const f32,
    nx: usize,
    mut c: usize,
    end: usize,
) -> usize {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_ps();
    // SAFETY: the caller's contract; a block touches `c − nx ..= c + 7 + nx`.
    unsafe {
        while c + 8 <= end {
            let mut s = _mm256_loadu_ps(x.add(c - 1));
            s = _mm256_add_ps(s, _mm256_loadu_ps(x.add(c + 1)));
            s = _mm256_add_ps(s, _mm256_loadu_ps(x.add(c - nx)));
            s = _mm256_add_ps(s, _mm256_loadu_ps(x.add(c + nx)));
            let ax = _mm256_sub_ps(
                _mm256_mul_ps(_mm256_loadu_ps(diag.add(c)), _mm256_loadu_ps(x.add(c))),
                s,
            );
            let v = _mm256_sub_ps(_mm256_loadu_ps(b.add(c)), ax);
            let fluid = _mm256_cmp_ps::<_CMP_NEQ_UQ>(_mm256_loadu_ps(inv.add(c)), zero);
            _mm256_storeu_ps(r.add(c), _mm256_and_ps(v, fluid));
            c += 8;
        }
    }
    c
}

#[cfg(test)]
mod tests;
