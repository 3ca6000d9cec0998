//! Between levels: bilinear prolongation and its transpose, restriction (McAdams et al. 2010).

use super::smooth::{Kernels, parallel};
use super::{FLUID, Level, PIECES, SOLID, parent};
use crate::sim::parallel::{Executor, Job, SharedMut, chunk_bounds};

/// The bilinear weights of fine index `i` on its parent and on the coarse neighbour on its side.
#[inline]
fn side(i: usize) -> (usize, usize) {
    let p = parent(i);
    // Even fine cells lie in the low half of their parent, odd ones in the high half.
    if i.is_multiple_of(2) {
        (p, p - 1)
    } else {
        (p, p + 1)
    }
}

/// The four coarse cells fine cell `(i, j)` interpolates from, with weights 9/16, 3/16, 3/16, 1/16.
///
/// A solid coarse neighbour has no value (a wall is a zero-flux, not a zero-pressure, boundary),
/// so its weight goes to the parent instead: the correction is extended flat into the wall
/// rather than pulled to zero there, which would act like a free surface. Air neighbours keep
/// their weight (pressure zero).
#[inline(always)]
fn stencil(i: usize, j: usize, coarse: &Level) -> [usize; 4] {
    let cnx = coarse.nx;
    let ((pi, si), (pj, sj)) = (side(i), side(j));
    let solid = |ci: usize, cj: usize| coarse.kind[ci + cj * cnx] == SOLID;
    let sx = if solid(si, pj) { pi } else { si };
    let sy = if solid(pi, sj) { pj } else { sj };
    let (dx, dy) = if solid(sx, sy) { (pi, pj) } else { (sx, sy) };
    [pi + pj * cnx, sx + pj * cnx, pi + sy * cnx, dx + dy * cnx]
}

const WEIGHTS: [f32; 4] = [0.5625, 0.1875, 0.1875, 0.0625];

/// Finds, for each of `fine`'s fluid cells in order, the four coarse cells it interpolates from
/// ([`stencil`]).
///
/// Away from solids the stencil follows from the cell's coordinates alone; only a cell whose
/// parent is next to a solid coarse cell (`near_solid`) looks at the coarse cell kinds.
pub(super) fn links(fine: &mut Level, coarse: &Level) {
    let (nx, cnx) = (fine.nx, coarse.nx);
    assert_eq!(coarse.near_solid.len(), coarse.nx * coarse.ny);
    let (mut j, mut row_start, mut row_end) = (0, 0, nx);
    let (mut pj, mut sj) = side(0);
    fine.links.clear();
    fine.links.reserve(fine.cells.len());
    for &c in &fine.cells {
        let c = c as usize;
        if c >= row_end {
            j = c / nx;
            row_start = j * nx;
            row_end = row_start + nx;
            (pj, sj) = side(j);
        }
        let i = c - row_start;
        let (pi, si) = side(i);
        let at = if coarse.near_solid[pi + pj * cnx] {
            stencil(i, j, coarse)
        } else {
            [pi + pj * cnx, si + pj * cnx, pi + sj * cnx, si + sj * cnx]
        };
        fine.links.push(at.map(|k| k as u32));
    }
}

/// `b_coarse ← Pᵀ·r_fine` over the coarse fluid cells.
///
/// Each coarse cell sums its fine cells' shares in fine-cell order. On several threads the
/// coarse rows are cut into bands; a band's job goes through the fine rows that reach it (fine
/// row `j` reaches coarse rows `j/2 ..= j/2 + 2`, see [`side`]), in the same order, and adds only
/// into its own rows, so every sum is formed as on one thread.
pub(super) fn restrict(fine: &Level, coarse: &mut Level, exec: &impl Executor) {
    let kind = &coarse.kind[..];
    if !parallel(fine, exec, Kernels::best(exec)) {
        restrict_rows::<false>(fine, &mut coarse.b, kind, 0, (0, fine.cells.len()));
        return;
    }
    let (fnx, fny, cnx) = (fine.nx, fine.ny, coarse.nx);
    let per = coarse.ny.div_ceil(PIECES);
    let jobs: Vec<Job> = coarse
        .b
        .chunks_mut(per * cnx)
        .enumerate()
        .map(|(band, out)| {
            Box::new(move || {
                let (r0, r1) = (band * per, band * per + out.len() / cnx);
                let (j0, j1) = ((2 * r0).saturating_sub(4), (2 * r1).min(fny));
                let a = fine.cells.partition_point(|&c| (c as usize) < j0 * fnx);
                let b = fine.cells.partition_point(|&c| (c as usize) < j1 * fnx);
                restrict_rows::<true>(fine, out, kind, r0 * cnx, (a, b));
            }) as Job
        })
        .collect();
    exec.run(jobs);
}

/// [`restrict`] into `out`, the coarse cells from `lo` on, from the fine fluid cells
/// `cells.0..cells.1` (in order), adding only the shares that land in `out` (`BAND`; without it
/// every share must, as when `out` is the whole level); then zero outside the coarse fluid.
///
/// The test per share is compiled out of the whole-level pass, where it made the restriction
/// half as slow again on one core.
fn restrict_rows<const BAND: bool>(
    fine: &Level,
    out: &mut [f32],
    kind: &[u8],
    lo: usize,
    cells: (usize, usize),
) {
    let hi = lo + out.len();
    out.fill(0.0);
    let (a, b) = cells;
    for (&c, at) in fine.cells[a..b].iter().zip(&fine.links[a..b]) {
        let v = fine.r[c as usize];
        for (&k, w) in at.iter().zip(WEIGHTS) {
            let k = k as usize;
            if !BAND || (lo..hi).contains(&k) {
                out[k - lo] += w * v;
            }
        }
    }
    for (b, &k) in out.iter_mut().zip(&kind[lo..hi]) {
        if k != FLUID {
            *b = 0.0;
        }
    }
}

/// `x_fine += P·x_coarse` over the fine fluid cells (coarse `x` is zero outside its fluid), in
/// chunks of fine cells on several threads.
pub(super) fn prolong(coarse: &Level, fine: &mut Level, exec: &impl Executor) {
    let xc = &coarse.x[..];
    let add = |cells: &[u32], links: &[[u32; 4]], x: SharedMut, n: usize| {
        for (&c, at) in cells.iter().zip(links) {
            let at = at.map(|k| k as usize);
            let v = WEIGHTS[0] * xc[at[0]]
                + WEIGHTS[1] * xc[at[1]]
                + WEIGHTS[2] * xc[at[2]]
                + WEIGHTS[3] * xc[at[3]];
            let c = c as usize;
            assert!(c < n);
            // SAFETY: `c` is inside `x` (asserted), and the fluid cells are distinct, so no
            // other job writes or reads this cell of `x` during the call.
            unsafe { *x.ptr().add(c) += v };
        }
    };
    let n = fine.x.len();
    // Each job writes its own fluid cells only (they are distinct) and reads coarse `x`.
    let x = SharedMut::new(&mut fine.x);
    let (cells, links) = (&fine.cells[..], &fine.links[..]);
    if !parallel(fine, exec, Kernels::best(exec)) {
        add(cells, links, x, n);
        return;
    }
    let bounds = chunk_bounds(cells.len());
    let add = &add;
    let jobs: Vec<Job> = bounds
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            Box::new(move || add(&cells[a..b], &links[a..b], x, n)) as Job
        })
        .collect();
    exec.run(jobs);
}
