//! Between levels: bilinear prolongation and its transpose, restriction (McAdams et al. 2010).
//!
//! Away from solids both are a tensor product of the 1-D weights `(1/4, 3/4, 3/4, 1/4)`, so
//! they run densely, row by row, over contiguous memory: restriction sums four fine rows into
//! one row of partial sums and then combines four partial sums per coarse cell; prolongation
//! forms each fine cell from its two coarse rows. Where a stencil would reach a solid coarse
//! cell it bends (see [`stencil`]); those few fine cells are listed once per build as [`Bend`]s,
//! and each transfer adds their difference from the straight stencil after the dense pass.
//!
//! Before, each transfer went through every fine fluid cell's four stored links: restriction as
//! scattered additions whose chains of stores and loads to the same coarse cells made it the
//! third of the finest level's time (0.11 ms a V-cycle at res 200, one core, against 0.22 for
//! all its smoothing and the residual).

use super::smooth::{Kernels, for_rows, parallel};
use super::{FLUID, Level, PIECES, SOLID, join_lists, parent};
use crate::sim::cpu::avx2_twins;
use crate::sim::parallel::{Executor, Job, SharedMut};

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

/// [`stencil`] before any bending: parent, side along the row, side across, diagonal.
#[inline(always)]
fn straight(i: usize, j: usize, cnx: usize) -> [usize; 4] {
    let ((pi, si), (pj, sj)) = (side(i), side(j));
    [pi + pj * cnx, si + pj * cnx, pi + sj * cnx, si + sj * cnx]
}

const WEIGHTS: [f32; 4] = [0.5625, 0.1875, 0.1875, 0.0625];

/// The 1-D weights of the parent and the side cell.
const NEAR: f32 = 0.75;
const FAR: f32 = 0.25;

/// One weight of a fine cell's stencil that [`stencil`] moves off a solid coarse cell (or off
/// the diagonal, when a side is solid): the straight stencil gives `w` to coarse cell `from`,
/// the bent one to `to`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Bend {
    /// The fine cell.
    cell: u32,
    from: u32,
    to: u32,
    w: f32,
}

/// Lists, in fine-cell order, the weights of `fine`'s fluid cells whose stencils bend away from
/// `coarse`'s solid cells.
///
/// Only a cell whose parent is next to a solid coarse cell (`near_solid`) can bend, so the
/// others are passed over by a lookup. From `parallel_from` fine fluid cells the cells are cut
/// into [`PIECES`] runs on `exec`, each listed alone into `lists` and the lists joined in order:
/// the same list.
pub(super) fn bends(
    fine: &mut Level,
    coarse: &Level,
    lists: &mut Vec<Vec<Bend>>,
    parallel_from: usize,
    exec: &impl Executor,
) {
    assert_eq!(coarse.near_solid.len(), coarse.nx * coarse.ny);
    let m = fine.cells.len();
    if m < parallel_from {
        fine.bends.clear();
        bends_of(&fine.cells, fine.nx, coarse, &mut fine.bends);
        return;
    }
    lists.resize_with(PIECES, Vec::new);
    let (cells, nx) = (&fine.cells, fine.nx);
    let jobs: Vec<Job> = lists
        .iter_mut()
        .enumerate()
        .map(|(k, list)| {
            let run = &cells[k * m / PIECES..(k + 1) * m / PIECES];
            Box::new(move || {
                list.clear();
                bends_of(run, nx, coarse, list);
            }) as Job
        })
        .collect();
    exec.run(jobs);
    join_lists(lists, &mut fine.bends);
}

/// Appends the bends of `cells` (fine fluid cells in index order, `nx` a row) to `out`.
fn bends_of(cells: &[u32], nx: usize, coarse: &Level, out: &mut Vec<Bend>) {
    let cnx = coarse.nx;
    // The current row, so that a cell's coordinates need no division.
    let (mut j, mut row_start, mut row_end) = (0, 0, 0);
    for &c in cells {
        if c as usize >= row_end {
            j = c as usize / nx;
            row_start = j * nx;
            row_end = row_start + nx;
        }
        let i = c as usize - row_start;
        if !coarse.near_solid[parent(i) + parent(j) * cnx] {
            continue;
        }
        let (from, to) = (straight(i, j, cnx), stencil(i, j, coarse));
        for n in 1..4 {
            if from[n] != to[n] {
                out.push(Bend {
                    cell: c,
                    from: from[n] as u32,
                    to: to[n] as u32,
                    w: WEIGHTS[n],
                });
            }
        }
    }
}

/// `b_coarse ← Pᵀ·r_fine` over the coarse fluid cells (zero elsewhere).
///
/// Each coarse row is formed alone from the four fine rows that reach it (fine row `j` reaches
/// coarse rows `j/2 ..= j/2 + 2`, see [`side`]), so on several threads the coarse rows are cut
/// into bands with the same sums as on one. The bends, a few hundred cells beside solids, are
/// added on the calling thread after the bands.
pub(super) fn restrict(fine: &Level, coarse: &mut Level, exec: &impl Executor) {
    let (cnx, cny) = (coarse.nx, coarse.ny);
    let par = parallel(fine, exec, Kernels::best(exec));
    let per = if par { cny.div_ceil(PIECES) } else { cny };
    // One row of partial sums per band: fine column `i` at `i + 2`, with two cells of zeros on
    // either side for the windows at the ends.
    let width = fine.nx + 5;
    let bands = cny.div_ceil(per);
    coarse.sums.resize(bands * width, 0.0);
    let kind = &coarse.kind[..];
    {
        let rows = coarse
            .b
            .chunks_mut(per * cnx)
            .zip(coarse.sums.chunks_mut(width));
        let jobs: Vec<Job> = rows
            .enumerate()
            .map(|(band, (out, sums))| {
                Box::new(move || restrict_rows(fine, kind, cnx, band * per, out, sums)) as Job
            })
            .collect();
        if par {
            exec.run(jobs);
        } else {
            jobs.into_iter().for_each(|job| job());
        }
    }
    let (b, r) = (&mut coarse.b, &fine.r);
    for bend in &fine.bends {
        let v = bend.w * r[bend.cell as usize];
        let (from, to) = (bend.from as usize, bend.to as usize);
        if kind[from] == FLUID {
            b[from] -= v;
        }
        if kind[to] == FLUID {
            b[to] += v;
        }
    }
}

/// Coarse rows `r0..` of the straight restriction into `out` (whole rows of `cnx` cells), with
/// `sums` as the row of partial sums.
fn restrict_rows(
    fine: &Level,
    kind: &[u8],
    cnx: usize,
    r0: usize,
    out: &mut [f32],
    sums: &mut [f32],
) {
    let (fnx, fny) = (fine.nx, fine.ny);
    for (k, row) in out.chunks_mut(cnx).enumerate() {
        row.fill(0.0);
        let cj = r0 + k;
        // Coarse row `cj` collects fine rows `2cj − 3 ..= 2cj`, inside the fine ring.
        let rows = [(3, FAR), (2, NEAR), (1, NEAR), (0, FAR)].map(|(back, w)| {
            (
                (2 * cj)
                    .checked_sub(back)
                    .filter(|&j| j >= 1 && j + 1 < fny),
                w,
            )
        });
        let (mut lo, mut hi) = (usize::MAX, 0);
        for (j, _) in rows {
            if let Some([a, b]) = j.map(|j| fine.spans[j].map(|v| v as usize))
                && a < b
            {
                (lo, hi) = (lo.min(a), hi.max(b));
            }
        }
        if lo >= hi {
            continue;
        }
        // Partial sums over columns `lo − 4 .. hi + 3` (the windows below read no further), the
        // four rows added in order.
        sums[lo.saturating_sub(2)..hi + 5].fill(0.0);
        for (j, w) in rows {
            let Some(j) = j else { continue };
            let [a, b] = fine.spans[j].map(|v| v as usize);
            if a >= b {
                continue;
            }
            add_scaled(
                &mut sums[a + 2..b + 2],
                &fine.r[j * fnx + a..j * fnx + b],
                w,
            );
        }
        // Coarse cell `ci` collects fine columns `2ci − 3 ..= 2ci`; those that reach `lo..hi`.
        let first = lo.div_ceil(2).max(1);
        let last = ((hi + 2) / 2).min(cnx - 2);
        if first <= last {
            combine(
                &mut row[first..=last],
                &kind[cj * cnx + first..=cj * cnx + last],
                &sums[2 * first - 1..2 * last + 3],
            );
        }
    }
}

/// `sums += w·r`, element by element.
#[inline(always)]
fn add_scaled_body(sums: &mut [f32], r: &[f32], w: f32) {
    for (s, &v) in sums.iter_mut().zip(r) {
        *s += w * v;
    }
}

/// Coarse cells of one row from the row of partial sums: cell `k` of `out` (a fluid cell by
/// `kind`, else left at zero) takes `sums[2k .. 2k + 4]` with the weights 1/4, 3/4, 3/4, 1/4.
#[inline(always)]
fn combine_body(out: &mut [f32], kind: &[u8], sums: &[f32]) {
    let n = out.len();
    let (kind, sums) = (&kind[..n], &sums[..2 * n + 2]);
    for k in 0..n {
        let v = FAR * sums[2 * k]
            + NEAR * sums[2 * k + 1]
            + NEAR * sums[2 * k + 2]
            + FAR * sums[2 * k + 3];
        out[k] = if kind[k] == FLUID { v } else { 0.0 };
    }
}

avx2_twins! {
    /// [`add_scaled_body`], compiled for AVX2 where the CPU has it.
    fn add_scaled / add_scaled_avx2 = add_scaled_body(sums: &mut [f32], r: &[f32], w: f32);

    /// [`combine_body`], compiled for AVX2 where the CPU has it.
    fn combine / combine_avx2 = combine_body(out: &mut [f32], kind: &[u8], sums: &[f32]);
}

/// `x_fine += P·x_coarse` over the fine fluid cells (coarse `x` is zero outside its fluid), row
/// by row, in bands of rows on several threads; each row adds its own bends.
pub(super) fn prolong(coarse: &Level, fine: &mut Level, exec: &impl Executor) {
    let (xc, cnx) = (&coarse.x[..], coarse.nx);
    let (fnx, fny) = (fine.nx, fine.ny);
    let n = fine.x.len();
    assert!(fine.inv_diag.len() == n && fine.spans.len() == fny);
    let (inv, spans, bends) = (&fine.inv_diag[..], &fine.spans[..], &fine.bends[..]);
    // Each row's job writes that row's fluid cells of `x` only, and reads coarse `x`.
    let x = SharedMut::new(&mut fine.x);
    let par = parallel(fine, exec, Kernels::best(exec));
    for_rows(spans, par, exec, |j, _| {
        let [lo, hi] = spans[j].map(|v| v as usize);
        if lo >= hi {
            return;
        }
        let (pj, sj) = side(j);
        let (near, far) = (&xc[pj * cnx..][..cnx], &xc[sj * cnx..][..cnx]);
        let (at, end) = (j * fnx + lo, j * fnx + hi);
        // Fine columns `2m` and `2m + 1` share the parent `m + 1`; their sides are `m` and
        // `m + 2` (see `side`). The pairs may reach one cell past the span at either end, which
        // is not fluid and gets nothing.
        let (m0, m1) = (lo / 2, (hi - 1) / 2);
        let pairs = m1 + 1 - m0;
        let first_cell = j * fnx + 2 * m0;
        assert!(m1 + 2 < cnx && first_cell + 2 * pairs <= n);
        // SAFETY: the cells are in this row of `x` (asserted), which only this job touches.
        let row = unsafe { std::slice::from_raw_parts_mut(x.ptr().add(first_cell), 2 * pairs) };
        prolong_row(
            row,
            &inv[first_cell..first_cell + 2 * pairs],
            &near[m0..m1 + 3],
            &far[m0..m1 + 3],
        );
        let ptr = x.ptr();
        let first = bends.partition_point(|b| (b.cell as usize) < at);
        for b in bends[first..]
            .iter()
            .take_while(|b| (b.cell as usize) < end)
        {
            let v = b.w * (xc[b.to as usize] - xc[b.from as usize]);
            // SAFETY: as above: the bend's cell is a fluid cell of this row.
            unsafe { *ptr.add(b.cell as usize) += v };
        }
    });
}

/// One fine row of [`prolong`]: `x[2m + e] += P·x_coarse` for the pairs `m` of columns, where
/// `near` and `far` are the parent and side coarse rows from the first pair's `m` on (two
/// cells longer) and `inv` is zero outside the fluid.
///
/// Each pair blends the coarse rows into three columns (`m`, `m + 1`, `m + 2`) and each cell
/// two of them, written with no dependence between pairs so that the loop vectorises.
#[inline(always)]
fn prolong_row_body(x: &mut [f32], inv: &[f32], near: &[f32], far: &[f32]) {
    let pairs = x.len() / 2;
    let (x, inv) = (&mut x[..2 * pairs], &inv[..2 * pairs]);
    let (near, far) = (&near[..pairs + 2], &far[..pairs + 2]);
    for m in 0..pairs {
        let col = |k: usize| NEAR * near[k] + FAR * far[k];
        let (a, b, c) = (col(m), col(m + 1), col(m + 2));
        let (v0, v1) = (NEAR * b + FAR * a, NEAR * b + FAR * c);
        x[2 * m] += if inv[2 * m] != 0.0 { v0 } else { 0.0 };
        x[2 * m + 1] += if inv[2 * m + 1] != 0.0 { v1 } else { 0.0 };
    }
}

avx2_twins! {
    /// [`prolong_row_body`], compiled for AVX2 where the CPU has it (the same operations, no
    /// fused multiply-add).
    fn prolong_row / prolong_row_avx2 = prolong_row_body(
        x: &mut [f32],
        inv: &[f32],
        near: &[f32],
        far: &[f32]
    );
}

#[cfg(test)]
mod tests {
    use super::super::Multigrid;
    use super::super::tests_support::pool;
    use super::*;
    use crate::sim::CellType;
    use crate::sim::parallel::Serial;
    use crate::sim::team::Team;

    /// A pool with a solid disk in the water and air pockets, so that stencils bend.
    fn hierarchy() -> Multigrid {
        let (nx, ny) = (203, 121);
        let (mut system, mut types) = pool(nx, ny, 95);
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let (dx, dy) = (i as f32 - 90.0, j as f32 - 45.0);
                if dx * dx + dy * dy < 13.0 * 13.0 {
                    types[i + j * nx] = CellType::Solid;
                }
            }
        }
        for k in 0..30 {
            types[(9 + k * 4) + (12 + k % 50) * nx] = CellType::Air;
        }
        super::super::tests_support::restencil(&mut system, &types);
        let fluid: Vec<u32> = (0..(nx * ny) as u32)
            .filter(|&c| system.diag[c as usize] > 0.0)
            .collect();
        let mut mg = Multigrid::default();
        mg.build(&system, &types, &fluid, ny);
        assert!(mg.depth() >= 3);
        // The finest level is large enough that a team cuts its transfers into bands.
        assert!(parallel(
            &mg.levels[0],
            &Team::new(3),
            Kernels::best(&Team::new(3))
        ));
        mg
    }

    /// Pseudo-random values on a level's fluid cells, zero elsewhere.
    fn on_fluid(level: &Level, seed: usize) -> Vec<f32> {
        let mut v = vec![0.0; level.nx * level.ny];
        for &c in &level.cells {
            v[c as usize] = ((c as usize * seed) % 23) as f32 / 23.0 - 0.4;
        }
        v
    }

    /// The transfers as they were: through each fine fluid cell's four bent stencil cells.
    fn by_stencils(fine: &Level, coarse: &Level, r: &[f32], xc: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let mut b = vec![0.0f32; coarse.nx * coarse.ny];
        let mut x = vec![0.0f32; fine.nx * fine.ny];
        for &c in &fine.cells {
            let c = c as usize;
            let at = stencil(c % fine.nx, c / fine.nx, coarse);
            for (k, w) in at.into_iter().zip(WEIGHTS) {
                b[k] += w * r[c];
                x[c] += w * xc[k];
            }
        }
        for (b, &k) in b.iter_mut().zip(&coarse.kind) {
            if k != FLUID {
                *b = 0.0;
            }
        }
        (b, x)
    }

    #[test]
    fn dense_transfers_with_bends_match_the_bent_stencils_on_every_level() {
        let mut mg = hierarchy();
        for l in 0..mg.depth() - 1 {
            let (done, rest) = mg.levels.split_at_mut(l + 1);
            let (fine, coarse) = (&mut done[l], &mut rest[0]);
            // The disk and the pockets bend stencils on the levels that resolve them.
            assert!(
                l > 1 || !fine.bends.is_empty(),
                "level {l} has no bent stencil"
            );
            fine.r = on_fluid(fine, 7);
            coarse.x = on_fluid(coarse, 11);
            let (want_b, want_x) = by_stencils(fine, coarse, &fine.r, &coarse.x);
            let team = Team::new(3);
            for threads in [false, true] {
                fine.x.fill(0.0);
                coarse.b.fill(f32::NAN);
                if threads {
                    restrict(fine, coarse, &team);
                    prolong(coarse, fine, &team);
                } else {
                    restrict(fine, coarse, &Serial);
                    prolong(coarse, fine, &Serial);
                }
                for (what, got, want) in [("b", &coarse.b, &want_b), ("x", &fine.x, &want_x)] {
                    for (k, (g, w)) in got.iter().zip(want.iter()).enumerate() {
                        assert!(
                            (g - w).abs() <= 1e-6 * (1.0 + w.abs()),
                            "level {l} {what}[{k}]: {g} against {w}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn restriction_is_the_transpose_of_prolongation() {
        let mut mg = hierarchy();
        let (done, rest) = mg.levels.split_at_mut(1);
        let (fine, coarse) = (&mut done[0], &mut rest[0]);
        fine.r = on_fluid(fine, 5);
        coarse.x = on_fluid(coarse, 3);
        restrict(fine, coarse, &Serial);
        fine.x.fill(0.0);
        prolong(coarse, fine, &Serial);
        let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(a, b)| (a * b) as f64).sum::<f64>();
        let (px_r, x_rr) = (dot(&fine.x, &fine.r), dot(&coarse.x, &coarse.b));
        assert!(
            (px_r - x_rr).abs() < 1e-5 * px_r.abs().max(1.0),
            "(P x)·r = {px_r}, x·(Pᵀ r) = {x_rr}"
        );
    }

    #[test]
    fn stale_residuals_outside_the_spans_do_not_reach_the_coarse_level() {
        let mut mg = hierarchy();
        let (done, rest) = mg.levels.split_at_mut(1);
        let (fine, coarse) = (&mut done[0], &mut rest[0]);
        fine.r = on_fluid(fine, 5);
        restrict(fine, coarse, &Serial);
        let clean = coarse.b.clone();
        // A residual left over from an earlier build, outside every row's span.
        for j in 0..fine.ny {
            let [lo, hi] = fine.spans[j];
            for i in (0..fine.nx).filter(|&i| (i as u32) < lo || (i as u32) >= hi) {
                fine.r[i + j * fine.nx] = 1e3;
            }
        }
        restrict(fine, coarse, &Serial);
        assert_eq!(coarse.b, clean);
    }
}
