//! The fluid cells of the solve's vector loops: cut into [`CHUNKS`] runs of equal shares, and
//! each run into the dense pieces that its loops sweep.
//!
//! Every vector is zero outside the fluid (and the system's diagonal is zero there), so a dense
//! loop over a stretch of grid indices computes what a loop over the fluid cells would, with
//! contiguous loads instead of an index list: about three times faster at res 200, where a
//! third of the body of water's stretch is air or solid (the walls, and the cells between a row's
//! last fluid cell and the next row's first).
//!
//! One stretch a run, from its first fluid cell to just past its last, was how the runs were
//! swept until 2026-12-24. But the last run holds the surface and every drop above it: at res
//! 200 its stretch reached from the water's top rows to the highest drop, 27,000–38,000 cells
//! against about 4,800 for each of the others (the stretches summed to 71,000 cells for
//! 38,000 fluid ones). On one thread that doubled the vector loops' work, and on eight the
//! last run took as long as the other seven together. So a run's stretch is now cut wherever
//! more than [`GAP`] cells without fluid lie between two fluid cells, into pieces that each
//! start at a multiple of four cells from the run's first: the dot products' four interleaved
//! partial sums then see every fluid cell in the same lane and order as in one stretch, and
//! skip only exact zeros, so the results are the same bits.

use crate::sim::parallel::{CHUNKS, Executor, Job, Serial, chunk_bounds, split_at_bounds};

/// Cells without fluid between two fluid cells of a run beyond which its sweep skips them
/// (starting a new piece): a piece's loop costs about as much to start as a few dozen cells.
const GAP: usize = 64;

/// The fluid cells cut into [`CHUNKS`] runs, each swept densely over its pieces.
#[derive(Clone, Debug)]
pub(super) struct CellChunks {
    /// Run `k` owns the grid indices `grid[k]..grid[k + 1]` of every vector it writes...
    pub(super) grid: [usize; CHUNKS + 1],
    /// ...and sweeps its pieces `pieces[first[k]..first[k + 1]]` within them: grid index ranges
    /// in order, each starting a multiple of four cells after the run's first fluid cell.
    pieces: Vec<(usize, usize)>,
    first: [usize; CHUNKS + 1],
    /// Whether the runs go to the executor.
    parallel: bool,
}

impl CellChunks {
    /// The runs of `fluid_cells` (grid indices in increasing order) in a grid of `n` cells;
    /// `parallel` says whether they go to the executor.
    pub(super) fn new(fluid_cells: &[u32], n: usize, parallel: bool) -> Self {
        debug_assert!(fluid_cells.windows(2).all(|w| w[0] < w[1]));
        let cells = chunk_bounds(fluid_cells.len());
        let mut grid = [n; CHUNKS + 1];
        grid[0] = 0;
        for k in 1..CHUNKS {
            grid[k] = fluid_cells.get(cells[k]).map_or(n, |&c| c as usize);
        }
        let mut pieces = Vec::new();
        let mut first = [0; CHUNKS + 1];
        for k in 0..CHUNKS {
            first[k] = pieces.len();
            let run = &fluid_cells[cells[k]..cells[k + 1]];
            let Some(&lo) = run.first() else {
                continue;
            };
            let lo = lo as usize;
            let (mut start, mut end) = (lo, lo + 1);
            for &c in &run[1..] {
                let c = c as usize;
                if c - end > GAP {
                    pieces.push((start, end));
                    // Back to the lane of `c` in a stretch from `lo`: at most three cells,
                    // all after `end`.
                    start = lo + ((c - lo) & !3);
                }
                end = c + 1;
            }
            pieces.push((start, end));
        }
        first[CHUNKS] = pieces.len();
        Self {
            grid,
            pieces,
            first,
            parallel,
        }
    }

    /// Run `k`'s pieces.
    pub(super) fn pieces_of(&self, k: usize) -> &[(usize, usize)] {
        &self.pieces[self.first[k]..self.first[k + 1]]
    }

    /// Every run's pieces, in order.
    pub(super) fn all_pieces(&self) -> &[(usize, usize)] {
        &self.pieces
    }

    /// Runs `jobs` (one a run) on `exec` if the runs are big enough, else here.
    pub(super) fn run(&self, exec: &impl Executor, jobs: Vec<Job>) {
        if self.parallel {
            exec.run(jobs);
        } else {
            Serial.run(jobs);
        }
    }

    /// Runs `f(piece, lo, acc)` for each piece of each run, in order, where `piece` is `out`
    /// at the piece's grid indices, `lo` its first grid index and `acc` the run's result
    /// (starting at `init`); returns the runs' results in run order (so that merging them does
    /// not depend on the thread count). With `zero_rest`, each run also zeroes its range of
    /// `out` outside its pieces: for a vector that must be zero outside the fluid and was not
    /// cleared whole first.
    pub(super) fn map_pieces<R: Send + Copy>(
        &self,
        exec: &impl Executor,
        out: &mut [f32],
        zero_rest: bool,
        init: R,
        f: impl Fn(&mut [f32], usize, &mut R) + Sync,
    ) -> [R; CHUNKS] {
        let mut results = [init; CHUNKS];
        let f = &f;
        let jobs: Vec<Job> = split_at_bounds(out, &self.grid)
            .into_iter()
            .zip(results.iter_mut())
            .enumerate()
            .map(|(k, (range, acc))| {
                let (pieces, at) = (self.pieces_of(k), self.grid[k]);
                Box::new(move || {
                    // `rest` is `out` from grid index `done` to the end of the run's range.
                    let (mut rest, mut done) = (range, at);
                    for &(lo, hi) in pieces {
                        let (gap, tail) = std::mem::take(&mut rest).split_at_mut(lo - done);
                        let (piece, tail) = tail.split_at_mut(hi - lo);
                        if zero_rest {
                            gap.fill(0.0);
                        }
                        f(piece, lo, acc);
                        (rest, done) = (tail, hi);
                    }
                    if zero_rest {
                        rest.fill(0.0);
                    }
                }) as Job
            })
            .collect();
        self.run(exec, jobs);
        results
    }

    /// `out ← x` over the whole grid, each run copying its range.
    pub(super) fn copy(&self, exec: &impl Executor, out: &mut [f32], x: &[f32]) {
        let jobs: Vec<Job> = split_at_bounds(out, &self.grid)
            .into_iter()
            .zip(&self.grid)
            .map(|(out, &at)| {
                let x = &x[at..at + out.len()];
                Box::new(move || out.copy_from_slice(x)) as Job
            })
            .collect();
        self.run(exec, jobs);
    }

    /// `x · y` over the pieces, in four interleaved partial sums a run (carried from piece to
    /// piece, so the loop can vectorise), then in run order: the same result on any number of
    /// threads.
    pub(super) fn dot(&self, exec: &impl Executor, x: &[f32], y: &[f32]) -> f64 {
        let mut parts = [0.0f64; CHUNKS];
        let jobs: Vec<Job> = parts
            .iter_mut()
            .enumerate()
            .map(|(k, part)| {
                let pieces = self.pieces_of(k);
                Box::new(move || {
                    let mut lanes = [0.0f64; 4];
                    for &(lo, hi) in pieces {
                        super::dot_lanes(&x[lo..hi], &y[lo..hi], &mut lanes);
                    }
                    *part = super::sum_lanes(lanes);
                }) as Job
            })
            .collect();
        self.run(exec, jobs);
        parts.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_is_cut_at_long_gaps_into_pieces_in_its_lanes() {
        // A body of cells 0..100 with one-cell holes, a drop at 300 and two at 1003 and 1005,
        // all in the last of the eight runs (of 11 or 12 cells each).
        let mut cells: Vec<u32> = (0..100).filter(|c| c % 10 != 3).collect();
        cells.extend([300, 1003, 1005]);
        let chunks = CellChunks::new(&cells, 2000, false);
        // Each run's pieces cover its fluid cells, in order, cut only at long gaps, in lane.
        for k in 0..CHUNKS {
            let pieces = chunks.pieces_of(k);
            let (lo, hi) = (chunks.grid[k], chunks.grid[k + 1]);
            let run: Vec<usize> = cells
                .iter()
                .map(|&c| c as usize)
                .filter(|c| (lo..hi).contains(c))
                .collect();
            for &c in &run {
                assert!(pieces.iter().any(|&(a, b)| (a..b).contains(&c)), "cell {c}");
            }
            for w in pieces.windows(2) {
                assert!(w[0].1 < w[1].0, "pieces overlap: {pieces:?}");
                // Only gaps longer than GAP cut.
                assert!(w[1].0 + 3 - w[0].1 > GAP, "{pieces:?}");
            }
            if let Some(&first) = run.first() {
                for &(a, b) in pieces {
                    assert_eq!((a - first) % 4, 0, "piece {a}..{b} out of lane");
                    assert!(a >= lo && b <= hi);
                }
            }
        }
        // The last run holds the drops: 300 on its own, 1003 and 1005 together.
        let last = chunks.pieces_of(CHUNKS - 1);
        assert!(
            last.iter()
                .any(|&(a, b)| (297..=300).contains(&a) && b == 301),
            "{last:?}"
        );
        assert!(
            last.iter()
                .any(|&(a, b)| (1000..=1003).contains(&a) && b == 1006),
            "{last:?}"
        );
    }

    #[test]
    fn pieces_give_the_dot_product_of_one_stretch_bit_for_bit() {
        // Values that round differently in any other order: the sum over pieces with carried
        // lanes must equal the one-stretch sum exactly, zeros between the pieces skipped.
        let n = 4000;
        let mut cells: Vec<u32> = (10..900).collect();
        cells.extend((1500..1530).chain([2201, 2203, 2950]).chain(3100..3300));
        let (mut x, mut y) = (vec![0.0f32; n], vec![0.0f32; n]);
        for &c in &cells {
            let c = c as usize;
            x[c] = 1.0 + (c as f32 * 0.37).sin() * 1e3;
            y[c] = (c as f32 * 1.3).cos() / 3.0;
        }
        let chunks = CellChunks::new(&cells, n, false);
        let one_stretch: f64 = (0..CHUNKS)
            .map(|k| {
                let run: Vec<usize> = cells
                    .iter()
                    .map(|&c| c as usize)
                    .filter(|c| (chunks.grid[k]..chunks.grid[k + 1]).contains(c))
                    .collect();
                match (run.first(), run.last()) {
                    (Some(&a), Some(&b)) => {
                        let mut lanes = [0.0; 4];
                        super::super::dot_lanes(&x[a..=b], &y[a..=b], &mut lanes);
                        super::super::sum_lanes(lanes)
                    }
                    _ => 0.0,
                }
            })
            .sum();
        assert!(chunks.all_pieces().len() > CHUNKS, "no run was cut");
        assert_eq!(chunks.dot(&Serial, &x, &y).to_bits(), one_stretch.to_bits());
    }

    #[test]
    fn the_zeroing_map_clears_the_gaps_and_writes_only_the_pieces() {
        let n = 3000;
        let cells: Vec<u32> = (100..200).chain(900..950).chain([2500]).collect();
        let chunks = CellChunks::new(&cells, n, false);
        let mut out = vec![7.0f32; n];
        let counts = chunks.map_pieces(&Serial, &mut out, true, 0usize, |piece, _, acc| {
            piece.fill(1.0);
            *acc += piece.len();
        });
        let written: usize = counts.iter().sum();
        assert_eq!(written, out.iter().filter(|&&v| v == 1.0).count());
        assert!(
            out.iter().all(|&v| v == 0.0 || v == 1.0),
            "a cell kept its old value"
        );
        for &c in &cells {
            assert_eq!(out[c as usize], 1.0, "fluid cell {c} not swept");
        }
        // The long gaps were skipped (zeroed, not swept).
        assert!(
            written < 100 + 50 + 1 + 3 * CHUNKS * 4,
            "{written} cells swept"
        );
    }
}
