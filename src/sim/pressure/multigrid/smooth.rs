//! Smoothing: red-black Gauss–Seidel half-sweeps, in place and in parallel, and the residual.

use super::{Level, PARALLEL_CELLS, PIECES};
use crate::sim::parallel::{Executor, Job};

/// A level's `x`, written at disjoint cells by several jobs at once.
#[derive(Clone, Copy)]
struct SharedX {
    ptr: *mut f32,
    len: usize,
}

// SAFETY: jobs share a `SharedX` only within one half-sweep, where each writes its own cells of
// one colour and reads only cells of the other colour (see `sweep`): no location is written by
// two jobs, or written by one while another reads it.
unsafe impl Send for SharedX {}
unsafe impl Sync for SharedX {}

impl SharedX {
    /// The start of `x` (a method, so closures capture the whole `SharedX`, not the bare
    /// pointer).
    fn ptr(self) -> *mut f32 {
        self.ptr
    }
}

/// One Gauss–Seidel half-sweep over the red (or black) cells, in place.
///
/// A cell's update reads only its four neighbours, which are of the other colour (or outside the
/// fluid, where `x` stays zero), so the cells of one colour can be updated in any order or all
/// at once with the same result. Big colours are cut into [`PIECES`] runs that the executor runs
/// concurrently, each writing straight into `x`.
pub(super) fn sweep(level: &mut Level, red: bool, exec: &impl Executor) {
    let Level {
        nx,
        inv_diag,
        red: reds,
        black,
        x,
        b,
        ..
    } = level;
    let cells: &[u32] = if red { reds } else { black };
    let nx = *nx;
    if cells.len() < PARALLEL_CELLS || exec.threads() == 1 {
        for &c in cells {
            let c = c as usize;
            x[c] = (b[c] + x[c - 1] + x[c + 1] + x[c - nx] + x[c + nx]) * inv_diag[c];
        }
        return;
    }
    // Every cell is inside the level's solid ring, so all four neighbours are in bounds; the
    // cells are in row order, so checking each run's ends checks them all.
    let len = x.len();
    let shared = SharedX {
        ptr: x.as_mut_ptr(),
        len,
    };
    let (b, inv_diag) = (&b[..], &inv_diag[..]);
    let per = cells.len().div_ceil(PIECES);
    let jobs: Vec<Job> = cells
        .chunks(per)
        .map(|piece| {
            let (first, last) = (piece[0] as usize, piece[piece.len() - 1] as usize);
            assert!(first >= nx && last + nx < shared.len && first <= last);
            Box::new(move || {
                let p = shared.ptr();
                for &c in piece {
                    let c = c as usize;
                    // SAFETY: `nx <= c < len − nx` (checked above for the run's ends, and the
                    // run is sorted), so every offset is inside `x`. This job alone writes `c`
                    // in this half-sweep, and no job writes the neighbours it reads (they are of
                    // the other colour or outside the fluid), so nothing races.
                    // (The sum runs in the serial loop's order, for bit-identical results.)
                    unsafe {
                        let sum = b[c]
                            + p.add(c - 1).read()
                            + p.add(c + 1).read()
                            + p.add(c - nx).read()
                            + p.add(c + nx).read();
                        p.add(c).write(sum * inv_diag[c]);
                    }
                }
            }) as Job
        })
        .collect();
    exec.run(jobs);
}

/// `r ← b − A·x` over the fluid cells (zero elsewhere).
pub(super) fn residual(level: &mut Level, _exec: &impl Executor) {
    let nx = level.nx;
    let Level {
        cells,
        diag,
        x,
        b,
        r,
        ..
    } = level;
    for &c in cells.iter() {
        let c = c as usize;
        r[c] = b[c] - (diag[c] * x[c] - (x[c - 1] + x[c + 1] + x[c - nx] + x[c + nx]));
    }
}
