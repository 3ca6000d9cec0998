//! The APIC gather's AVX2 kernel: the portable `gather_apic` for eight particles at a time.
//!
//! APIC (Jiang et al. 2015) reads back, besides the velocity, the gradient of the renormalised
//! interpolant `Σ w·u / Σ w` over the faces that carry information, which doubles the sums of the
//! PIC/FLIP gather and made the scalar loop about three times as slow as that kernel. As there,
//! the face records come two at a time through plain loads and a transpose (`corner_fields`),
//! and every sum is formed in the portable loop's order without fused multiply-adds, so both
//! give bit-identical results.

use super::super::super::MacGrid;
use super::super::FaceRecord;
use glam::{Mat2, Vec2};

/// Gathers the longest multiple of eight particles from the start of `positions` with AVX2,
/// setting their velocities and affine matrices, and returns how many that was: zero where the
/// CPU lacks AVX2, leaving every particle to the portable loop.
pub(in super::super) fn gather_apic(
    grid: &MacGrid,
    faces: (&[FaceRecord], &[FaceRecord]),
    positions: &[Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
) -> usize {
    if !super::gathers_here(grid, faces) {
        return 0;
    }
    #[cfg(target_arch = "x86_64")]
    {
        let n = positions.len().min(velocities.len()).min(affine.len()) / 8 * 8;
        // SAFETY: the CPU has AVX2 (checked above), and both face arrays hold a record for every
        // cell of the grid (checked above), which is all the kernel indexes.
        unsafe {
            gather_apic_avx2(
                grid,
                faces,
                &positions[..n],
                &mut velocities[..n],
                &mut affine[..n],
            )
        };
        n
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (positions, velocities, affine);
        0
    }
}

/// One velocity component for eight particles from the stencil at grid coordinates
/// `(fx, fy)`: `(mask, value, ∂/∂x, ∂/∂y)` as the portable `gather_faces_apic` forms them from
/// `MacGrid::stencil_with_gradient`; `mask` is set where some face around the particle is known.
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
    inv_h: std::arch::x86_64::__m256,
) -> [std::arch::x86_64::__m256; 4] {
    use std::arch::x86_64::*;
    let (c, w, [tx, ty, sx, sy]) = super::bilinear8_parts(fx, fy, nx, ny);
    let neg = |v: __m256| _mm256_xor_ps(v, _mm256_set1_ps(-0.0));
    let g = |v: __m256| _mm256_mul_ps(v, inv_h);
    // The weights' gradients, as `MacGrid::stencil_with_gradient` orders them.
    let grad = [
        (g(neg(sy)), g(neg(sx))),
        (g(sy), g(neg(tx))),
        (g(neg(ty)), g(sx)),
        (g(ty), g(tx)),
    ];
    // SAFETY: the caller's contract, and `c` comes from `bilinear8_parts`' clamps.
    let corners = unsafe { super::corner_fields(faces, c, nx) };
    let zero = _mm256_setzero_ps();
    let (mut ws, mut value) = (zero, zero);
    let (mut gwx, mut gwy, mut gvx, mut gvy) = (zero, zero, zero, zero);
    for (k, &[known, u, _]) in corners.iter().enumerate() {
        let (dx, dy) = grad[k];
        ws = _mm256_add_ps(ws, _mm256_mul_ps(w[k], known));
        value = _mm256_add_ps(value, _mm256_mul_ps(w[k], u));
        gwx = _mm256_add_ps(gwx, _mm256_mul_ps(dx, known));
        gwy = _mm256_add_ps(gwy, _mm256_mul_ps(dy, known));
        gvx = _mm256_add_ps(gvx, _mm256_mul_ps(dx, u));
        gvy = _mm256_add_ps(gvy, _mm256_mul_ps(dy, u));
    }
    // The portable loop gives up where `ws <= 0`: keep the lanes where that is false.
    let mask = _mm256_cmp_ps::<_CMP_NLE_UQ>(ws, zero);
    let value = _mm256_div_ps(value, ws);
    let slope =
        |gv: __m256, gw: __m256| _mm256_div_ps(_mm256_sub_ps(gv, _mm256_mul_ps(gw, value)), ws);
    [mask, value, slope(gvx, gwx), slope(gvy, gwy)]
}

/// The kernel: the portable `gather_apic` for eight particles a time.
///
/// # Safety
/// The CPU must have AVX2, and both face arrays must hold a record for each of the grid's cells.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gather_apic_avx2(
    grid: &MacGrid,
    (u_faces, v_faces): (&[FaceRecord], &[FaceRecord]),
    positions: &[Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
) {
    use std::arch::x86_64::*;
    let (nx, ny) = (grid.nx as i32, grid.ny as i32);
    let (uf, vf) = (
        u_faces.as_ptr() as *const f32,
        v_faces.as_ptr() as *const f32,
    );
    let inv = _mm256_set1_ps(grid.inv_cell_size);
    let half = _mm256_set1_ps(0.5);
    let zero = _mm256_setzero_ps();
    for ((p8, v8), a8) in positions
        .chunks_exact(8)
        .zip(velocities.chunks_exact_mut(8))
        .zip(affine.chunks_exact_mut(8))
    {
        let (gx, gy) = super::load8(p8, inv);
        let (mut u, mut v) = ([0.0f32; 8], [0.0f32; 8]);
        for k in 0..8 {
            (u[k], v[k]) = (v8[k].x, v8[k].y);
        }
        let mut out = [[0.0f32; 8]; 6];
        // SAFETY: AVX2 and the face arrays' size are this function's own contract; the loads
        // and stores are of eight floats from and to local arrays of eight.
        unsafe {
            let [mu, su, sux, suy] = component(uf, gx, _mm256_sub_ps(gy, half), nx, ny, inv);
            let [mv, sv, svx, svy] = component(vf, _mm256_sub_ps(gx, half), gy, nx, ny, inv);
            let results = [
                _mm256_blendv_ps(_mm256_loadu_ps(u.as_ptr()), su, mu),
                _mm256_blendv_ps(_mm256_loadu_ps(v.as_ptr()), sv, mv),
                _mm256_blendv_ps(zero, sux, mu),
                _mm256_blendv_ps(zero, suy, mu),
                _mm256_blendv_ps(zero, svx, mv),
                _mm256_blendv_ps(zero, svy, mv),
            ];
            for (o, r) in out.iter_mut().zip(results) {
                _mm256_storeu_ps(o.as_mut_ptr(), r);
            }
        }
        for k in 0..8 {
            v8[k] = Vec2::new(out[0][k], out[1][k]);
            a8[k] = Mat2::from_cols(
                Vec2::new(out[2][k], out[3][k]),
                Vec2::new(out[4][k], out[5][k]),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::to_particles::gather_apic_portable;
    use super::*;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn avx2_apic_gather_matches_the_portable_loop_bit_for_bit() {
        let grid = MacGrid::new(181, 101, 0.03);
        let mut rng = StdRng::seed_from_u64(13);
        let n = grid.nx * grid.ny;
        // Faces: a third unknown (whole stencils of them too), some zeros of both signs.
        let record = |rng: &mut StdRng| match rng.random_range(0..6) {
            0 | 1 => [0.0; 4],
            2 => [1.0, -0.0, 0.0, 0.0],
            _ => [1.0, rng.random_range(-3.0..3.0), 0.0, 0.0],
        };
        let mut u_faces: Vec<FaceRecord> = (0..n).map(|_| record(&mut rng)).collect();
        let v_faces: Vec<FaceRecord> = (0..n).map(|_| record(&mut rng)).collect();
        u_faces[..4 * grid.nx].fill([0.0; 4]);
        let size = Vec2::new(grid.nx as f32, grid.ny as f32) * grid.cell_size;
        let mut positions: Vec<Vec2> = (0..20_003)
            .map(|_| Vec2::new(rng.random_range(0.0..size.x), rng.random_range(0.0..size.y)))
            .collect();
        // Walls, corners, exact cell boundaries, and a stretch of rows with no known u face.
        positions.extend([Vec2::ZERO, size, Vec2::new(0.03 * 7.0, 0.03 * 9.5)]);
        positions.extend((0..16).map(|k| Vec2::new(0.1 + 0.2 * k as f32, 0.04)));
        let start: Vec<Vec2> = positions
            .iter()
            .map(|_| Vec2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)))
            .collect();
        let stale = vec![Mat2::from_cols_array(&[9.0, 9.0, 9.0, 9.0]); positions.len()];
        let (mut fast_v, mut fast_a) = (start.clone(), stale.clone());
        let faces = (&u_faces[..], &v_faces[..]);
        let done = gather_apic(&grid, faces, &positions, &mut fast_v, &mut fast_a);
        gather_apic_portable(
            &grid,
            faces,
            &positions[done..],
            &mut fast_v[done..],
            &mut fast_a[done..],
        );
        let (mut slow_v, mut slow_a) = (start.clone(), stale);
        gather_apic_portable(&grid, faces, &positions, &mut slow_v, &mut slow_a);
        let bits = |v: &[Vec2]| -> Vec<[u32; 2]> {
            v.iter().map(|v| [v.x.to_bits(), v.y.to_bits()]).collect()
        };
        let mat_bits = |a: &[Mat2]| -> Vec<[u32; 4]> {
            a.iter()
                .map(|m| m.to_cols_array().map(f32::to_bits))
                .collect()
        };
        assert_eq!(bits(&fast_v), bits(&slow_v));
        assert_eq!(mat_bits(&fast_a), mat_bits(&slow_a));
        // Particles with no known u face keep their u and get no u gradient.
        let k = positions.len() - 1;
        assert_eq!(slow_v[k].x, start[k].x);
        assert_eq!(slow_a[k].x_axis, Vec2::ZERO);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            assert_eq!(done, positions.len() / 8 * 8, "the AVX2 kernel ran");
        }
    }
}
