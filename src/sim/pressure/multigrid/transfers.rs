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
pub(super) fn stencil(i: usize, j: usize, coarse: &Level) -> [usize; 4] {
    let cnx = coarse.nx;
    let ((pi, si), (pj, sj)) = (side(i), side(j));
    let solid = |ci: usize, cj: usize| coarse.kind[ci + cj * cnx] == SOLID;
    let sx = if solid(si, pj) { pi } else { si };
    let sy = if solid(pi, sj) { pj } else { sj };
    let (dx, dy) = if solid(sx, sy) { (pi, pj) } else { (sx, sy) };
    [pi + pj * cnx, sx + pj * cnx, pi + sy * cnx, dx + dy * cnx]
}

const WEIGHTS: [f32; 4] = [0.5625, 0.1875, 0.1875, 0.0625];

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
