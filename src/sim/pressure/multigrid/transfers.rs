//! Between levels: bilinear prolongation and its transpose, restriction (McAdams et al. 2010).

use super::{FLUID, Level, SOLID, parent};
use crate::sim::parallel::Executor;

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
pub(super) fn restrict(fine: &Level, coarse: &mut Level) {
    coarse.b.fill(0.0);
    for (&c, at) in fine.cells.iter().zip(&fine.links) {
        let v = fine.r[c as usize];
        for (&k, w) in at.iter().zip(WEIGHTS) {
            coarse.b[k as usize] += w * v;
        }
    }
    for (b, &k) in coarse.b.iter_mut().zip(&coarse.kind) {
        if k != FLUID {
            *b = 0.0;
        }
    }
}

/// `x_fine += P·x_coarse` over the fine fluid cells (coarse `x` is zero outside its fluid).
pub(super) fn prolong(coarse: &Level, fine: &mut Level, _exec: &impl Executor) {
    let xc = &coarse.x;
    for (&c, at) in fine.cells.iter().zip(&fine.links) {
        let at = at.map(|k| k as usize);
        fine.x[c as usize] += WEIGHTS[0] * xc[at[0]]
            + WEIGHTS[1] * xc[at[1]]
            + WEIGHTS[2] * xc[at[2]]
            + WEIGHTS[3] * xc[at[3]];
    }
}
