//! Which particles the collision pass may skip, eight at a time.
//!
//! Most particles touch nothing: inside the tank, out of every obstacle's reach and nowhere near
//! crossing one, [`super::collide_particles`] leaves them as they are and counts nothing for
//! them. It used to find that out particle by particle, a chain of branches and a loop over the
//! obstacles for each, about 9% of a res-200 step on one core. Here eight particles go through
//! one AVX2 register at a time (chosen at run time: the binary targets baseline x86-64), and a
//! group that passes is skipped whole; any other group goes through the particle-by-particle
//! pass, which decides as it always did.
//!
//! The test repeats that pass's arithmetic operation for operation (no fused multiply-add), so
//! a group passes only if every one of its particles would have taken the pass's early exit:
//! skipping it changes no result.

use super::{Obstacle, SubstepMotion, Tank};
#[cfg(doc)]
use crate::sim::cpu::has_avx2;
use glam::Vec2;

/// What the test compares against: the sub-step's motion, the obstacles and the tank.
#[derive(Clone, Copy)]
pub(super) struct Reach<'a> {
    pub motion: &'a SubstepMotion<'a>,
    /// Every obstacle, for tunnelling.
    pub detect: &'a [Obstacle],
    /// The obstacles collisions push out of.
    pub obstacles: &'a [Obstacle],
    pub tank: Tank,
    pub radius: f32,
}

/// Whether particles `k..k + 8` are all finite, inside the tank, out of reach of every obstacle
/// and, against every obstacle, with both ends of their path beyond one side of its bounding
/// box: the particles [`super::collide_particles`] leaves alone without a count, when the user's
/// walls are empty. `false` when unsure, when fewer than eight particles are left, or without
/// AVX2 ([`crate::sim::cpu::has_avx2`]: the caller checks it once).
pub(super) fn all_eight(positions: &[Vec2], velocities: &[Vec2], k: usize, reach: Reach) -> bool {
    let end = k + 8;
    if end > positions.len() || end > velocities.len() {
        return false;
    }
    let start = reach.motion.start;
    let start = if start.len() >= end {
        Some(&start[k..end])
    } else if start.len() <= k {
        None
    } else {
        return false;
    };
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: the caller checked `has_avx2()`; the slices hold eight particles each.
        unsafe { all_eight_avx2(&positions[k..end], &velocities[k..end], start, reach) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (start, reach);
        false
    }
}

/// [`all_eight`]'s test.
///
/// # Safety
/// The CPU must have AVX2, and every slice must hold eight particles.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn all_eight_avx2(
    positions: &[Vec2],
    velocities: &[Vec2],
    start: Option<&[Vec2]>,
    reach: Reach,
) -> bool {
    use std::arch::x86_64::*;
    let load = |s: &[Vec2]| {
        let (mut x, mut y) = ([0.0f32; 8], [0.0f32; 8]);
        for (k, p) in s.iter().take(8).enumerate() {
            (x[k], y[k]) = (p.x, p.y);
        }
        // SAFETY: loads of eight floats from local arrays of eight.
        unsafe { (_mm256_loadu_ps(x.as_ptr()), _mm256_loadu_ps(y.as_ptr())) }
    };
    let splat = |v: f32| _mm256_set1_ps(v);
    let (px, py) = load(positions);
    let (vx, vy) = load(velocities);
    let finite = |v: __m256| {
        _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_andnot_ps(splat(-0.0), v), splat(f32::INFINITY))
    };
    let Tank { min, max, .. } = reach.tank;
    let mut ok = _mm256_and_ps(
        _mm256_and_ps(finite(px), finite(py)),
        _mm256_and_ps(finite(vx), finite(vy)),
    );
    ok = _mm256_and_ps(
        ok,
        _mm256_and_ps(
            _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GE_OQ>(px, splat(min.x)),
                _mm256_cmp_ps::<_CMP_LE_OQ>(px, splat(max.x)),
            ),
            _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GE_OQ>(py, splat(min.y)),
                _mm256_cmp_ps::<_CMP_LE_OQ>(py, splat(max.y)),
            ),
        ),
    );
    let motion = reach.motion;
    // `start − (centre − velocity·dt)` below, with the start kept or, as the pass finds it,
    // `p − (v − dv)·dt`.
    let (sx, sy) = match start {
        Some(s) => load(s),
        None => {
            let dt = splat(motion.dt);
            (
                _mm256_sub_ps(px, _mm256_mul_ps(_mm256_sub_ps(vx, splat(motion.dv.x)), dt)),
                _mm256_sub_ps(py, _mm256_mul_ps(_mm256_sub_ps(vy, splat(motion.dv.y)), dt)),
            )
        }
    };
    let away = |o: &Obstacle| {
        let (dx, dy) = (
            _mm256_sub_ps(px, splat(o.position.x)),
            _mm256_sub_ps(py, splat(o.position.y)),
        );
        let d2 = _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy));
        let reach = o.radius + reach.radius;
        (
            dx,
            dy,
            _mm256_cmp_ps::<_CMP_GE_OQ>(d2, splat(reach * reach)),
        )
    };
    for o in reach.obstacles {
        ok = _mm256_and_ps(ok, away(o).2);
    }
    for o in reach.detect {
        let (bx, by, far) = away(o);
        let was = o.position - o.velocity * motion.dt;
        let (ax, ay) = (
            _mm256_sub_ps(sx, splat(was.x)),
            _mm256_sub_ps(sy, splat(was.y)),
        );
        let (r, nr) = (splat(o.radius), splat(-o.radius));
        let beyond = |a: __m256, b: __m256| {
            _mm256_or_ps(
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_GT_OQ>(a, r),
                    _mm256_cmp_ps::<_CMP_GT_OQ>(b, r),
                ),
                _mm256_and_ps(
                    _mm256_cmp_ps::<_CMP_LT_OQ>(a, nr),
                    _mm256_cmp_ps::<_CMP_LT_OQ>(b, nr),
                ),
            )
        };
        ok = _mm256_and_ps(
            ok,
            _mm256_and_ps(far, _mm256_or_ps(beyond(ax, bx), beyond(ay, by))),
        );
    }
    _mm256_movemask_ps(ok) == 0xff
}
