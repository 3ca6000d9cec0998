//! The transfers' AVX2 kernels: the PIC/FLIP gather and the splat's stencils, eight particles
//! at a time.
//!
//! The binary targets baseline x86-64, which has no AVX2, so these kernels are compiled with
//! `#[target_feature(enable = "avx2")]` and chosen at run time, only when the CPU reports AVX2
//! (Intel since 2013, AMD since 2015); elsewhere the portable loops run. A perf profile put the
//! portable gather and splat at about 30 ns a particle each at res 200, most of it scalar
//! bookkeeping: two or three bilinear stencils a particle (float to int, clamps, four weights
//! each), and for the gather 24 loads from face records. Here the stencils are
//! computed for eight particles in one go, and the gather loads each pair of neighbouring
//! records with one load a particle and transposes eight particles' loads into registers
//! ([`corner_fields`]; hardware gathers were several times slower on AMD's cores); the
//! splat's additions stay scalar, in particle order (eight lanes would collide on shared faces).
//!
//! Each kernel performs the portable loop's operations in the same order, lane by lane, and uses
//! no fused multiply-add, so both give bit-identical results (tests check it on a tank's worth of
//! random particles): which CPU ran a step never changes its result.

use super::super::MacGrid;
use super::{FaceRecord, Stencils};
use crate::sim::cpu::has_avx2;
use glam::Vec2;

mod apic;
pub(super) use apic::gather_apic;

/// Calls `f(k, stencils)` for the longest multiple of eight particles from the start of
/// `positions`, in order, with their stencils computed eight at a time, and returns how many
/// that was: zero where the CPU lacks AVX2, leaving every particle to the portable loop.
///
/// The kernel fills eight stencils at a time and `f` runs here, in the caller's code, so the
/// compiler inlines the splat's additions into the caller's loop; called from inside the kernel,
/// `f` stayed a call per particle.
#[inline(always)]
pub(super) fn for_each_stencil(
    grid: &MacGrid,
    positions: &[Vec2],
    mut f: impl FnMut(usize, &Stencils),
) -> usize {
    if !(has_avx2() && grid.nx >= 2 && grid.ny >= 2) {
        return 0;
    }
    #[cfg(target_arch = "x86_64")]
    {
        let n = positions.len() / 8 * 8;
        let none = (0, [0.0; 4]);
        let mut eight = [Stencils {
            cell: 0,
            u: none,
            v: none,
            d: none,
        }; 8];
        for (block, p8) in positions[..n].chunks_exact(8).enumerate() {
            // SAFETY: the CPU has AVX2 (checked above).
            unsafe { stencils8(grid, p8, &mut eight) };
            for (k, s) in eight.iter().enumerate() {
                f(block * 8 + k, s);
            }
        }
        n
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (positions, &mut f);
        0
    }
}

/// `(v as i32).clamp(0, hi)` in each lane: truncation equals the saturating cast for every
/// coordinate inside the grid, which is where collisions keep the particles.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn clamp_index8(v: std::arch::x86_64::__m256, hi: i32) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    _mm256_min_epi32(
        _mm256_max_epi32(_mm256_cvttps_epi32(v), _mm256_setzero_si256()),
        _mm256_set1_epi32(hi),
    )
}

/// The bilinear stencil of eight points at grid coordinates `(fx, fy)`: the lower-left node's
/// index and the four weights, as the portable `bilinear` computes them.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn bilinear8(
    fx: std::arch::x86_64::__m256,
    fy: std::arch::x86_64::__m256,
    nx: i32,
    ny: i32,
) -> (std::arch::x86_64::__m256i, [std::arch::x86_64::__m256; 4]) {
    let (c, w, _) = bilinear8_parts(fx, fy, nx, ny);
    (c, w)
}

/// [`bilinear8`] plus the fractions it weighs by, `[tx, ty, 1 − tx, 1 − ty]` (for the weights'
/// gradients).
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn bilinear8_parts(
    fx: std::arch::x86_64::__m256,
    fy: std::arch::x86_64::__m256,
    nx: i32,
    ny: i32,
) -> (
    std::arch::x86_64::__m256i,
    [std::arch::x86_64::__m256; 4],
    [std::arch::x86_64::__m256; 4],
) {
    use std::arch::x86_64::*;
    let (zero, one) = (_mm256_setzero_ps(), _mm256_set1_ps(1.0));
    // `(f as i32).clamp(0, n − 2)`.
    let (ix, iy) = (clamp_index8(fx, nx - 2), clamp_index8(fy, ny - 2));
    // `(f − i as f32).clamp(0.0, 1.0)`.
    let frac = |v: __m256, i: __m256i| {
        _mm256_min_ps(
            _mm256_max_ps(_mm256_sub_ps(v, _mm256_cvtepi32_ps(i)), zero),
            one,
        )
    };
    let (tx, ty) = (frac(fx, ix), frac(fy, iy));
    let (sx, sy) = (_mm256_sub_ps(one, tx), _mm256_sub_ps(one, ty));
    let w = [
        _mm256_mul_ps(sx, sy),
        _mm256_mul_ps(tx, sy),
        _mm256_mul_ps(sx, ty),
        _mm256_mul_ps(tx, ty),
    ];
    let c = _mm256_add_epi32(ix, _mm256_mullo_epi32(iy, _mm256_set1_epi32(nx)));
    (c, w, [tx, ty, sx, sy])
}

/// Loads the coordinates of eight particles, scaled to grid units.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn load8(
    p8: &[Vec2],
    inv: std::arch::x86_64::__m256,
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
    use std::arch::x86_64::*;
    let (mut x, mut y) = ([0.0f32; 8], [0.0f32; 8]);
    for k in 0..8 {
        (x[k], y[k]) = (p8[k].x, p8[k].y);
    }
    // SAFETY: loads of eight floats from local arrays of eight.
    unsafe {
        (
            _mm256_mul_ps(_mm256_loadu_ps(x.as_ptr()), inv),
            _mm256_mul_ps(_mm256_loadu_ps(y.as_ptr()), inv),
        )
    }
}

/// The splat's stencils of the eight particles `p8`, into `eight`.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn stencils8(grid: &MacGrid, p8: &[Vec2], eight: &mut [Stencils; 8]) {
    use std::arch::x86_64::*;
    let (nx, ny) = (grid.nx as i32, grid.ny as i32);
    let inv = _mm256_set1_ps(grid.inv_cell_size);
    let half = _mm256_set1_ps(0.5);
    let store_i = |v: __m256i| {
        let mut out = [0i32; 8];
        // SAFETY: a store of eight integers into a local array of eight.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr() as *mut __m256i, v) };
        out
    };
    let store_w = |w: [__m256; 4]| {
        let mut out = [[0.0f32; 8]; 4];
        for (o, w) in out.iter_mut().zip(w) {
            // SAFETY: a store of eight floats into a local array of eight.
            unsafe { _mm256_storeu_ps(o.as_mut_ptr(), w) };
        }
        out
    };
    let (gx, gy) = load8(p8, inv);
    let (cu, wu) = bilinear8(gx, _mm256_sub_ps(gy, half), nx, ny);
    let (cv, wv) = bilinear8(_mm256_sub_ps(gx, half), gy, nx, ny);
    let (cd, wd) = bilinear8(_mm256_sub_ps(gx, half), _mm256_sub_ps(gy, half), nx, ny);
    // `(g as isize).clamp(0, n − 1)`: the cell holding the centre.
    let cell = _mm256_add_epi32(
        clamp_index8(gx, nx - 1),
        _mm256_mullo_epi32(clamp_index8(gy, ny - 1), _mm256_set1_epi32(nx)),
    );
    let (cu, cv, cd, cell) = (store_i(cu), store_i(cv), store_i(cd), store_i(cell));
    let (wu, wv, wd) = (store_w(wu), store_w(wv), store_w(wd));
    for (k, s) in eight.iter_mut().enumerate() {
        let lane = |w: &[[f32; 8]; 4]| [w[0][k], w[1][k], w[2][k], w[3][k]];
        *s = Stencils {
            cell: cell[k] as usize,
            u: (cu[k] as usize, lane(&wu)),
            v: (cv[k] as usize, lane(&wv)),
            d: (cd[k] as usize, lane(&wd)),
        };
    }
}

/// Whether a gather kernel can run here on `faces`: the CPU has AVX2 and both face arrays hold
/// a record for every cell of the grid, which is all the kernels index.
fn gathers_here(grid: &MacGrid, faces: (&[FaceRecord], &[FaceRecord])) -> bool {
    let cells = grid.nx * grid.ny;
    let fits = faces.0.len() >= cells && faces.1.len() >= cells && grid.nx >= 2 && grid.ny >= 2;
    fits && has_avx2()
}

/// Gathers the longest multiple of eight particles from the start of `positions` with AVX2 and
/// returns how many that was: zero where the CPU lacks AVX2, leaving every particle to the
/// portable loop.
pub(super) fn gather(
    grid: &MacGrid,
    faces: (&[FaceRecord], &[FaceRecord]),
    positions: &[Vec2],
    velocities: &mut [Vec2],
    flip_ratio: f32,
) -> usize {
    if !gathers_here(grid, faces) {
        return 0;
    }
    #[cfg(target_arch = "x86_64")]
    {
        let n = positions.len().min(velocities.len()) / 8 * 8;
        // SAFETY: the CPU has AVX2 (checked above), and both face arrays hold a record for every
        // cell of the grid (checked above), which is all the kernel indexes.
        unsafe {
            gather_avx2(
                grid,
                faces,
                &positions[..n],
                &mut velocities[..n],
                flip_ratio,
            )
        };
        n
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (positions, velocities, flip_ratio);
        0
    }
}

/// One velocity component for eight particles: `(known, value, change)` as the portable
/// `gather_faces` sums them, from the stencil at grid coordinates `(fx, fy)`.
///
/// A stencil's two lower corners are neighbouring records, six floats in a row, and so are its
/// two upper ones: each pair comes in with one load per particle, and an 8×8 transpose turns
/// the eight particles' loads into one register per corner and field. Hardware gathers (one per
/// corner and field, 12 a component) cost several times more on AMD's cores, where a perf
/// profile put them at 14% of a res-200 step on one core.
///
/// # Safety
/// The CPU must have AVX2, and `faces` must point at one four-float record for each of the
/// grid's `nx × ny` cells.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn component(
    faces: *const f32,
    fx: std::arch::x86_64::__m256,
    fy: std::arch::x86_64::__m256,
    nx: i32,
    ny: i32,
) -> [std::arch::x86_64::__m256; 3] {
    use std::arch::x86_64::*;
    let (c, w) = bilinear8(fx, fy, nx, ny);
    // SAFETY: the caller's contract, and `c` comes from `bilinear8`'s clamps.
    let corners = unsafe { corner_fields(faces, c, nx) };
    let mut sums = [_mm256_setzero_ps(); 3];
    for (k, fields) in corners.iter().enumerate() {
        for (sum, &f) in sums.iter_mut().zip(fields) {
            *sum = _mm256_add_ps(*sum, _mm256_mul_ps(w[k], f));
        }
    }
    sums
}

/// The three fields of the four corner records of eight stencils whose lower-left nodes are `c`
/// (`[corner][field]`, corners `c`, `c + 1`, `c + nx`, `c + nx + 1`), loaded a pair of neighbouring
/// records (eight floats, [`FaceRecord`]) at a time and transposed into one register per corner
/// and field.
///
/// # Safety
/// The CPU must have AVX2; `faces` must point at one four-float record for each of the grid's
/// cells, and `c` be clamped as [`bilinear8`] clamps it (so `c + nx + 1` is a cell).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn corner_fields(
    faces: *const f32,
    c: std::arch::x86_64::__m256i,
    nx: i32,
) -> [[std::arch::x86_64::__m256; 3]; 4] {
    use std::arch::x86_64::*;
    let mut lower_left = [0i32; 8];
    // SAFETY: a store of eight integers into a local array of eight.
    unsafe { _mm256_storeu_si256(lower_left.as_mut_ptr() as *mut __m256i, c) };
    let rows = |offset: i32| -> [__m256; 8] {
        std::array::from_fn(|p| {
            let at = (4 * (lower_left[p] + offset)) as usize;
            // SAFETY: `c + nx + 1 ≤ (nx − 1) + (ny − 1)·nx < nx·ny` by the clamps, so both
            // records read (`c + offset` and the next, eight floats) are inside `faces` (the
            // caller's contract).
            unsafe { _mm256_loadu_ps(faces.add(at)) }
        })
    };
    let (lower, upper) = (transpose8(rows(0)), transpose8(rows(nx)));
    [
        [lower[0], lower[1], lower[2]],
        [lower[4], lower[5], lower[6]],
        [upper[0], upper[1], upper[2]],
        [upper[4], upper[5], upper[6]],
    ]
}

/// `out[m]`'s lane `p` is `rows[p]`'s lane `m`.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn transpose8(r: [std::arch::x86_64::__m256; 8]) -> [std::arch::x86_64::__m256; 8] {
    use std::arch::x86_64::*;
    // Pairs of rows interleaved, then quads, then the 128-bit halves swapped into place.
    let t: [__m256; 8] = std::array::from_fn(|k| {
        let (a, b) = (r[k / 2 * 2], r[k / 2 * 2 + 1]);
        if k % 2 == 0 {
            _mm256_unpacklo_ps(a, b)
        } else {
            _mm256_unpackhi_ps(a, b)
        }
    });
    let s = [
        _mm256_shuffle_ps::<0x44>(t[0], t[2]),
        _mm256_shuffle_ps::<0xEE>(t[0], t[2]),
        _mm256_shuffle_ps::<0x44>(t[1], t[3]),
        _mm256_shuffle_ps::<0xEE>(t[1], t[3]),
        _mm256_shuffle_ps::<0x44>(t[4], t[6]),
        _mm256_shuffle_ps::<0xEE>(t[4], t[6]),
        _mm256_shuffle_ps::<0x44>(t[5], t[7]),
        _mm256_shuffle_ps::<0xEE>(t[5], t[7]),
    ];
    [
        _mm256_permute2f128_ps::<0x20>(s[0], s[4]),
        _mm256_permute2f128_ps::<0x20>(s[1], s[5]),
        _mm256_permute2f128_ps::<0x20>(s[2], s[6]),
        _mm256_permute2f128_ps::<0x20>(s[3], s[7]),
        _mm256_permute2f128_ps::<0x31>(s[0], s[4]),
        _mm256_permute2f128_ps::<0x31>(s[1], s[5]),
        _mm256_permute2f128_ps::<0x31>(s[2], s[6]),
        _mm256_permute2f128_ps::<0x31>(s[3], s[7]),
    ]
}

/// The kernel: the portable `gather_flip` for eight particles a time.
///
/// # Safety
/// The CPU must have AVX2, and both face arrays must hold a record for each of the grid's cells.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gather_avx2(
    grid: &MacGrid,
    faces: (&[FaceRecord], &[FaceRecord]),
    positions: &[Vec2],
    velocities: &mut [Vec2],
    flip_ratio: f32,
) {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_ps();
    let (keep, take) = (_mm256_set1_ps(1.0 - flip_ratio), _mm256_set1_ps(flip_ratio));
    let blend = |vel: __m256, [known, value, delta]: [__m256; 3]| {
        let pic = _mm256_div_ps(value, known);
        let change = _mm256_div_ps(delta, known);
        let new = _mm256_add_ps(
            _mm256_mul_ps(keep, pic),
            _mm256_mul_ps(take, _mm256_add_ps(vel, change)),
        );
        // Where no face around the particle is known, it keeps its own velocity.
        _mm256_blendv_ps(vel, new, _mm256_cmp_ps::<_CMP_GT_OQ>(known, zero))
    };
    // SAFETY: this function's own contract.
    unsafe { each_eight(grid, faces, positions, velocities, blend) };
}

/// The loop of both gathers: for each eight `points`, each velocity component's face sums at
/// them (`[known, value, change]`, as the portable `gather_faces` sums them) and the entry's
/// component as it was go through `f`, which gives the new one.
///
/// # Safety
/// The CPU must have AVX2, and both face arrays must hold a record for each of the grid's cells.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn each_eight(
    grid: &MacGrid,
    (u_faces, v_faces): (&[FaceRecord], &[FaceRecord]),
    points: &[Vec2],
    values: &mut [Vec2],
    f: impl Fn(std::arch::x86_64::__m256, [std::arch::x86_64::__m256; 3]) -> std::arch::x86_64::__m256,
) {
    use std::arch::x86_64::*;
    let (nx, ny) = (grid.nx as i32, grid.ny as i32);
    let (uf, vf) = (
        u_faces.as_ptr() as *const f32,
        v_faces.as_ptr() as *const f32,
    );
    let inv = _mm256_set1_ps(grid.inv_cell_size);
    let half = _mm256_set1_ps(0.5);
    for (p8, v8) in points.chunks_exact(8).zip(values.chunks_exact_mut(8)) {
        let (gx, gy) = load8(p8, inv);
        let (mut u, mut v) = ([0.0f32; 8], [0.0f32; 8]);
        for k in 0..8 {
            (u[k], v[k]) = (v8[k].x, v8[k].y);
        }
        // SAFETY: AVX2 and the face arrays' size are this function's own contract; the loads
        // and stores are of eight floats from and to local arrays of eight.
        unsafe {
            let su = component(uf, gx, _mm256_sub_ps(gy, half), nx, ny);
            let sv = component(vf, _mm256_sub_ps(gx, half), gy, nx, ny);
            let nu = f(_mm256_loadu_ps(u.as_ptr()), su);
            let nv = f(_mm256_loadu_ps(v.as_ptr()), sv);
            _mm256_storeu_ps(u.as_mut_ptr(), nu);
            _mm256_storeu_ps(v.as_mut_ptr(), nv);
        }
        for k in 0..8 {
            v8[k] = Vec2::new(u[k], v[k]);
        }
    }
}

/// Replaces each of the longest multiple of eight entries of `out` with the grid velocity at
/// the matching point of `points`, as the portable `SplatBuffers::grid_velocity` samples it
/// (a component without a known face keeps `out`'s), and returns how many that was: zero where
/// the CPU lacks AVX2.
pub(super) fn sample(
    grid: &MacGrid,
    faces: (&[FaceRecord], &[FaceRecord]),
    points: &[Vec2],
    out: &mut [Vec2],
) -> usize {
    if !gathers_here(grid, faces) {
        return 0;
    }
    #[cfg(target_arch = "x86_64")]
    {
        let n = points.len().min(out.len()) / 8 * 8;
        // SAFETY: the CPU has AVX2 and both face arrays hold a record for every cell of the
        // grid (checked above), which is all the kernel indexes.
        unsafe { sample_avx2(grid, faces, &points[..n], &mut out[..n]) };
        n
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (points, out);
        0
    }
}

/// The kernel of [`sample`]: the PIC part of [`gather_avx2`], eight points at a time.
///
/// # Safety
/// The CPU must have AVX2, and both face arrays must hold a record for each of the grid's cells.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sample_avx2(
    grid: &MacGrid,
    faces: (&[FaceRecord], &[FaceRecord]),
    points: &[Vec2],
    out: &mut [Vec2],
) {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_ps();
    let pic = |old: __m256, [known, value, _]: [__m256; 3]| {
        let new = _mm256_div_ps(value, known);
        _mm256_blendv_ps(old, new, _mm256_cmp_ps::<_CMP_GT_OQ>(known, zero))
    };
    // SAFETY: this function's own contract.
    unsafe { each_eight(grid, faces, points, out, pic) };
}

#[cfg(test)]
mod tests;
