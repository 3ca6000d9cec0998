//! Tests of the AVX2 kernels: the same bits as the portable ones.

use super::super::stencils;
use super::super::to_particles::gather_flip_portable;
use super::*;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

#[test]
fn avx2_grid_velocity_samples_match_the_portable_ones_bit_for_bit() {
    let grid = MacGrid::new(181, 101, 0.03);
    let mut rng = StdRng::seed_from_u64(11);
    let n = grid.nx * grid.ny;
    // A third of the faces unknown, so that some points keep their fallback's components.
    let record = |rng: &mut StdRng| match rng.random_range(0..3) {
        0 => [0.0; 4],
        _ => [
            1.0,
            rng.random_range(-3.0..3.0),
            rng.random_range(-0.5..0.5),
            0.0,
        ],
    };
    let buffers = super::super::SplatBuffers {
        u_faces: (0..n).map(|_| record(&mut rng)).collect(),
        v_faces: (0..n).map(|_| record(&mut rng)).collect(),
        ..Default::default()
    };
    let size = Vec2::new(grid.nx as f32, grid.ny as f32) * grid.cell_size;
    let mut points: Vec<Vec2> = (0..20_005)
        .map(|_| Vec2::new(rng.random_range(0.0..size.x), rng.random_range(0.0..size.y)))
        .collect();
    points.extend([Vec2::ZERO, size, Vec2::new(0.03 * 7.0, 0.03 * 9.5)]);
    let fallback: Vec<Vec2> = points
        .iter()
        .map(|_| Vec2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)))
        .collect();
    let mut fast = fallback.clone();
    buffers.grid_velocities(&grid, &points, &mut fast);
    let slow: Vec<Vec2> = points
        .iter()
        .zip(&fallback)
        .map(|(&p, &f)| buffers.grid_velocity(&grid, p, f))
        .collect();
    let bits = |v: &[Vec2]| -> Vec<[u32; 2]> {
        v.iter().map(|v| [v.x.to_bits(), v.y.to_bits()]).collect()
    };
    assert_eq!(bits(&fast), bits(&slow));
    assert!(
        fast.iter().zip(&fallback).any(|(a, b)| a.x == b.x),
        "some kept a fallback"
    );
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        let mut out = fallback.clone();
        let done = sample(
            &grid,
            (&buffers.u_faces, &buffers.v_faces),
            &points,
            &mut out,
        );
        assert_eq!(done, points.len() / 8 * 8, "the AVX2 kernel ran");
    }
}

#[test]
fn avx2_gather_matches_the_portable_loop_bit_for_bit() {
    let grid = MacGrid::new(181, 101, 0.03);
    let mut rng = StdRng::seed_from_u64(7);
    let n = grid.nx * grid.ny;
    // Faces: a third unknown, the rest random values and changes; some zeros of both signs.
    let record = |rng: &mut StdRng| match rng.random_range(0..6) {
        0 | 1 => [0.0; 4],
        2 => [1.0, -0.0, 0.0, 0.0],
        _ => [
            1.0,
            rng.random_range(-3.0..3.0),
            rng.random_range(-0.5..0.5),
            0.0,
        ],
    };
    let u_faces: Vec<FaceRecord> = (0..n).map(|_| record(&mut rng)).collect();
    let v_faces: Vec<FaceRecord> = (0..n).map(|_| record(&mut rng)).collect();
    // Particles inside the tank, on its walls and on exact cell boundaries.
    let size = Vec2::new(grid.nx as f32, grid.ny as f32) * grid.cell_size;
    let mut positions: Vec<Vec2> = (0..20_003)
        .map(|_| Vec2::new(rng.random_range(0.0..size.x), rng.random_range(0.0..size.y)))
        .collect();
    positions.extend([Vec2::ZERO, size, Vec2::new(0.03 * 7.0, 0.03 * 9.5)]);
    let start: Vec<Vec2> = positions
        .iter()
        .map(|_| Vec2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)))
        .collect();
    for flip_ratio in [0.0, 0.9, 1.0] {
        let mut fast = start.clone();
        let done = gather(
            &grid,
            (&u_faces, &v_faces),
            &positions,
            &mut fast,
            flip_ratio,
        );
        gather_flip_portable(
            &grid,
            (&u_faces, &v_faces),
            &positions[done..],
            &mut fast[done..],
            flip_ratio,
        );
        let mut slow = start.clone();
        gather_flip_portable(
            &grid,
            (&u_faces, &v_faces),
            &positions,
            &mut slow,
            flip_ratio,
        );
        let bits = |v: &[Vec2]| -> Vec<[u32; 2]> {
            v.iter().map(|v| [v.x.to_bits(), v.y.to_bits()]).collect()
        };
        assert_eq!(bits(&fast), bits(&slow), "flip ratio {flip_ratio}");
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            assert_eq!(done, positions.len() / 8 * 8, "the AVX2 kernel ran");
        }
    }
}

#[test]
fn avx2_splat_stencils_match_the_portable_ones_bit_for_bit() {
    let grid = MacGrid::new(181, 101, 0.03);
    let mut rng = StdRng::seed_from_u64(11);
    let size = Vec2::new(grid.nx as f32, grid.ny as f32) * grid.cell_size;
    let mut positions: Vec<Vec2> = (0..10_005)
        .map(|_| Vec2::new(rng.random_range(0.0..size.x), rng.random_range(0.0..size.y)))
        .collect();
    // Walls, corners and exact cell boundaries.
    positions.extend([
        Vec2::ZERO,
        size,
        Vec2::new(0.03 * 7.0, 0.03 * 9.5),
        Vec2::new(0.015, 0.015),
    ]);
    let mut seen = Vec::new();
    let done = for_each_stencil(&grid, &positions, |k, s| seen.push((k, *s)));
    assert_eq!(seen.len(), done);
    for (k, s) in seen {
        assert_eq!(
            s,
            stencils(&grid, positions[k]),
            "particle {k} at {}",
            positions[k]
        );
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        assert_eq!(done, positions.len() / 8 * 8, "the AVX2 kernel ran");
    }
}
