//! Moving the particles over a sub-step: forward Euler or the midpoint rule through the grid.
//!
//! Müller's Ten Minute Physics #18 moves each particle with its own velocity, `x += v·dt`. That
//! is forward Euler, first order in time: on a curved path a particle steps along the tangent
//! and lands off the path by about `|v|²·dt²/(2R)` for a path of radius `R`. In a sloshing wave
//! the particles run on orbits, so each sub-step pushes them outwards a little, and the wave
//! loses its shape; where the flow converges (a jet meeting a wall) straight steps overshoot
//! into each other and the water compresses until separation and drift compensation undo it.
//!
//! Zhu & Bridson (*Animating sand as a fluid*, 2005) and Bridson (*Fluid Simulation for
//! Computer Graphics*, ch. 7) instead move FLIP particles through the grid's divergence-free
//! velocity field with a second-order Runge–Kutta rule. Here it is the midpoint rule with one
//! grid sample a particle: half a sub-step with the particle's own velocity to the midpoint,
//! then the whole sub-step with the grid velocity at the midpoint, sampled from the faces the
//! last grid-to-particle gather packed ([`SplatBuffers::grid_velocity`]). With APIC the
//! particle's own velocity *is* the grid velocity at its position (the gather has just set it),
//! so this is exactly the midpoint rule through the grid field; with PIC/FLIP the half step
//! uses the particle's FLIP velocity, which differs from the grid's by the FLIP detail.
//!
//! Measured (2026-12-24, this project's 2-core VM; README, "Midpoint moves"): the tank at
//! res 200 kept 99.65% of its volume on average over 240 steps instead of 99.34%, with 30% less
//! divergence left and one solver iteration fewer a step, for 0.5–0.7 ms a step; the sloshing
//! wave at res 50 with APIC kept 83% of its amplitude after five periods instead of 63% (16
//! runs each). With APIC a particle whose field is not resolved over the sub-step moves by
//! Euler instead (`resolved`): without that, lone surface particles with a steep affine
//! velocity sat still at 1–2 m/s, and the slosh at res 50 with separation below 0.9 diameters
//! read 88% kept over runs that scattered four times as widely as Euler's (75% with it, 66%
//! with Euler). Only the tank's scene file chooses it: with it the other scenes each failed a
//! test (still water at the slosh scene's settings moved at 5.6e-4 m/s in one run, over the
//! 5e-4 bound, though neighbouring resolutions show no difference from Euler; a floating disk
//! kept bobbing; the dam break's front stepped back at res 40).
//!
//! Each particle moves alone, so the chunks run in parallel with the same result on any
//! executor.

use super::parallel::{Executor, for_chunks2};
use super::transfer::SplatBuffers;
use super::{MacGrid, Tank, Transfer};
use glam::Vec2;

/// The grid velocity the next sub-step's midpoint moves read, as a snapshot keeps it so that a
/// resumed session moves its particles exactly as the uninterrupted one would: per cell, the
/// velocity on its left (`u`) and bottom (`v`) face, and which of the two the last gather knew
/// (`known`: bit 0 for `u`, bit 1 for `v`; an unknown face's velocity is 0). All three are empty
/// when no gather has run yet.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Flow {
    /// Left-face velocities, m/s.
    pub u: Vec<f32>,
    /// Bottom-face velocities, m/s.
    pub v: Vec<f32>,
    /// Known faces, two bits a cell.
    pub known: Vec<u8>,
}

impl Flow {
    /// Whether it holds no velocities.
    pub fn is_empty(&self) -> bool {
        self.known.is_empty()
    }
}

/// Particles whose midpoints are sampled in one go (on the stack).
const BLOCK: usize = 256;

/// Moves every particle over `dt` by the midpoint rule through the grid velocity the last
/// gather packed into `faces` (which must be packed for `grid`:
/// [`SplatBuffers::has_packed_faces`]), then adds `dv` to its velocity. The midpoint is kept
/// inside `tank`; the end point is left to the collision stage, as with Euler. With `transfer`
/// APIC a particle whose midpoint velocity is not resolved moves by Euler (`resolved`).
#[expect(
    clippy::too_many_arguments,
    reason = "the grid and its packed faces, the tank, two particle slices, the sub-step and the transfer"
)]
pub fn advect_midpoint(
    grid: &MacGrid,
    faces: &SplatBuffers,
    tank: Tank,
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    dt: f32,
    dv: Vec2,
    transfer: Transfer,
    exec: &impl Executor,
) {
    debug_assert!(faces.has_packed_faces(grid));
    let apic = transfer == Transfer::Apic;
    for_chunks2(exec, positions, velocities, |_, pos, vel| {
        let (mut mid, mut u) = ([Vec2::ZERO; BLOCK], [Vec2::ZERO; BLOCK]);
        for (pos, vel) in pos.chunks_mut(BLOCK).zip(vel.chunks_mut(BLOCK)) {
            let n = pos.len();
            for k in 0..n {
                mid[k] = (pos[k] + 0.5 * dt * vel[k]).clamp(tank.min, tank.max);
                u[k] = vel[k];
            }
            faces.grid_velocities(grid, &mid[..n], &mut u[..n]);
            for k in 0..n {
                let u = if apic { resolved(u[k], vel[k]) } else { u[k] };
                pos[k] += u * dt;
                vel[k] += dv;
            }
        }
    });
}

/// The velocity an APIC particle moves with: the grid's at its midpoint, `mid`, unless that
/// differs from the particle's own, `own`, by more than [`UNRESOLVED`] of its speed, in which
/// case its own (Euler's move).
///
/// With APIC a particle's own velocity is the grid's at its position, so `mid − own` is how
/// much the field changes over half a sub-step along the particle's path: `½·dt·|C·v|`, `C`
/// its velocity gradient. The midpoint rule is second order only while that is small. A
/// particle alone at the surface can carry a gradient of 100–400 per second that its own splat
/// keeps alive (the pressure solve does not see a divergence-free strain); at `½·dt·|C|` near
/// 1 its midpoint lands where the field points elsewhere, and the particle moved against its
/// own velocity and stayed where it was, its speed growing to 1–2 m/s in a gentle slosh (res
/// 200, 2026-12-24) where Euler moves kept every particle under 0.5 m/s. On a resolved orbit
/// the two velocities differ by `½·ω·dt` of the speed (5% at `ω·dt = 0.1`).
///
/// With PIC/FLIP a particle's velocity differs from the grid's by the FLIP detail, so the same
/// difference would not measure the field; there the sloshing particles showed no such speeds
/// (the same res-200 slosh: at most 0.42 m/s) and the midpoint is always taken.
#[inline(always)]
fn resolved(mid: Vec2, own: Vec2) -> Vec2 {
    if (mid - own).length_squared() > UNRESOLVED * UNRESOLVED * own.length_squared() {
        own
    } else {
        mid
    }
}

/// The share of a particle's speed by which the grid velocity at its midpoint may differ from
/// its own before an APIC particle moves by Euler instead (`resolved`). At ½ the res-200
/// slosh still had particles at 0.66 m/s; at ¼ at most 0.46, as with Euler moves.
pub const UNRESOLVED: f32 = 0.25;

/// Moves every particle over `dt` with its own velocity, then adds `dv` to it (forward Euler).
pub fn advect_euler(
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    dt: f32,
    dv: Vec2,
    exec: &impl Executor,
) {
    for_chunks2(exec, positions, velocities, |_, pos, vel| {
        for (p, v) in pos.iter_mut().zip(vel.iter_mut()) {
            *p += *v * dt;
            *v += dv;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::parallel::{ScopedThreads, Serial};
    use crate::sim::transfer::grid_to_particles;
    use crate::sim::{CellType, Transfer};

    /// A grid of 40 × 40 cells of 0.05 m, all fluid, holding the linear field `field` (of the
    /// offset from the middle), with its faces packed as the gather packs them. Bilinear
    /// interpolation reproduces a linear field exactly, so the sampled velocity is the field's
    /// at any point.
    fn linear(field: impl Fn(Vec2) -> Vec2) -> (MacGrid, SplatBuffers, Vec2) {
        let mut grid = MacGrid::new(40, 40, 0.05);
        let centre = Vec2::splat(1.0);
        let h = grid.cell_size;
        for j in 0..grid.ny {
            for i in 0..grid.nx {
                let c = grid.index(i, j);
                grid.cell_type[c] = CellType::Fluid;
                // u on the left face (x = i·h, y = (j + ½)·h), v on the bottom one (x = (i + ½)·h, y = j·h).
                let (x, y) = (i as f32 * h, j as f32 * h);
                grid.u[c] = field(Vec2::new(x, y + 0.5 * h) - centre).x;
                grid.v[c] = field(Vec2::new(x + 0.5 * h, y) - centre).y;
            }
        }
        grid.u_prev.clone_from(&grid.u);
        grid.v_prev.clone_from(&grid.v);
        let mut buffers = SplatBuffers::default();
        let (p, mut v) = ([centre], [Vec2::ZERO]);
        grid_to_particles(
            &grid,
            &mut buffers,
            &p,
            &mut v,
            &mut [],
            Transfer::Flip,
            1.0,
            &Serial,
        );
        assert!(buffers.has_packed_faces(&grid));
        (grid, buffers, centre)
    }

    /// [`linear`] with the rigid rotation `u = ω × (x − centre)` at `ω` rad/s.
    fn rotating(omega: f32) -> (MacGrid, SplatBuffers, Vec2) {
        linear(move |r| omega * r.perp())
    }

    /// Radius after one revolution of a particle that starts 0.5 m from the centre, in 63
    /// sub-steps of ω·dt = 0.1, its own velocity reset to the field's after each (what the
    /// gather does between sub-steps).
    fn radius_after_a_revolution(midpoint: Option<Transfer>) -> f32 {
        let omega = 2.0;
        let (grid, faces, centre) = rotating(omega);
        let tank = Tank::of_grid(&grid, 0.01);
        let dt = 0.1 / omega;
        let field = |p: Vec2| omega * (p - centre).perp();
        let mut p = [centre + Vec2::new(0.5, 0.0)];
        let mut v = [field(p[0])];
        for _ in 0..63 {
            if let Some(transfer) = midpoint {
                let zero = Vec2::ZERO;
                advect_midpoint(
                    &grid, &faces, tank, &mut p, &mut v, dt, zero, transfer, &Serial,
                );
            } else {
                advect_euler(&mut p, &mut v, dt, Vec2::ZERO, &Serial);
            }
            v[0] = field(p[0]);
        }
        (p[0] - centre).length()
    }

    #[test]
    fn midpoint_rule_keeps_a_particle_on_its_circle_where_euler_spirals_out() {
        // Per sub-step of angle θ = ω·dt the radius grows by |1 + iθ| = √(1 + θ²) with Euler and
        // by |1 + iθ − θ²/2| = √(1 + θ⁴/4) with the midpoint rule. Over 63 steps of θ = 0.1:
        // 1.01^31.5 = 1.368 against (1 + 2.5e-5)^31.5 = 1.0008.
        // The orbit is resolved (the midpoint velocity differs from the particle's by 5%), so
        // APIC's fallback to Euler never fires and both transfers take the midpoint.
        let euler = radius_after_a_revolution(None) / 0.5;
        assert!((euler - 1.368).abs() < 5e-3, "Euler: radius × {euler}");
        for transfer in [Transfer::Flip, Transfer::Apic] {
            let midpoint = radius_after_a_revolution(Some(transfer)) / 0.5;
            assert!(
                (midpoint - 1.0008).abs() < 5e-4,
                "midpoint, {transfer:?}: radius × {midpoint}"
            );
        }
    }

    #[test]
    fn an_apic_particle_in_a_strain_too_steep_for_its_sub_step_moves_by_euler() {
        // The strain u = (s·x, −s·y) at s = 150 per second over a sub-step of 1/60 s: ½·dt·s is
        // 1.25, so the midpoint lies where the field has turned. A particle 0.1 m right of and
        // 0.2 m above the stagnation point moves at (15, −30) m/s; its midpoint, 0.125 m right
        // and 0.25 m lower, is below the stagnation point, where the field is (33.75, +7.5).
        let dt = 1.0 / 60.0;
        // PIC/FLIP takes the midpoint: the particle rises while its velocity points down.
        let (p0, v0, flip) = strain_move(150.0, Transfer::Flip, dt);
        let centre = Vec2::splat(1.0);
        let mid = centre + Vec2::new(0.1 + 0.125, 0.2 - 0.25);
        let want = p0 + Vec2::new(150.0, -150.0) * (mid - centre) * dt;
        assert!((flip - want).length() < 1e-4, "{flip} against {want}");
        assert!(flip.y > p0.y);
        // APIC sees its own velocity is the grid's, and that the midpoint's differs by more
        // than UNRESOLVED of it: it moves with its own, as Euler would.
        assert_eq!(strain_move(150.0, Transfer::Apic, dt).2, p0 + v0 * dt);
        // A gentle strain (½·dt·s = 0.05) is resolved: APIC takes the midpoint too.
        let (p0, v0, apic) = strain_move(6.0, Transfer::Apic, dt);
        let mid = p0 + 0.5 * dt * v0 - centre;
        let want = p0 + Vec2::new(6.0 * mid.x, -6.0 * mid.y) * dt;
        assert!((apic - want).length() < 1e-5, "{apic} against {want}");
        assert_ne!(apic, p0 + v0 * dt);
    }

    /// One midpoint move over `dt` with `transfer` of a particle 0.1 m right of and 0.2 m above
    /// the stagnation point of the strain `u = (s·x, −s·y)` about the grid's middle, moving with
    /// the field there: its start, its velocity and where it ends.
    fn strain_move(s: f32, transfer: Transfer, dt: f32) -> (Vec2, Vec2, Vec2) {
        let (grid, faces, centre) = linear(move |r| Vec2::new(s * r.x, -s * r.y));
        let tank = Tank::of_grid(&grid, 0.01);
        let p0 = centre + Vec2::new(0.1, 0.2);
        let v0 = Vec2::new(s * 0.1, -s * 0.2);
        let (mut p, mut v) = ([p0], [v0]);
        let zero = Vec2::ZERO;
        advect_midpoint(
            &grid, &faces, tank, &mut p, &mut v, dt, zero, transfer, &Serial,
        );
        (p0, v0, p[0])
    }

    #[test]
    fn a_particle_with_no_known_face_around_it_moves_with_its_own_velocity() {
        // Air all round: no face is known, so the midpoint rule falls back to the particle's
        // velocity, and the move is Euler's. Gravity is added after the move, as with Euler.
        let mut grid = MacGrid::new(20, 20, 0.1);
        grid.u.fill(5.0);
        grid.v.fill(-5.0);
        let mut faces = SplatBuffers::default();
        let (p0, v0) = (Vec2::new(1.0, 1.0), Vec2::new(0.3, 0.4));
        grid_to_particles(
            &grid,
            &mut faces,
            &[p0],
            &mut [v0],
            &mut [],
            Transfer::Flip,
            0.9,
            &Serial,
        );
        let tank = Tank::of_grid(&grid, 0.01);
        let (mut p, mut v) = ([p0], [v0]);
        let dv = Vec2::new(0.0, -0.1);
        advect_midpoint(
            &grid,
            &faces,
            tank,
            &mut p,
            &mut v,
            0.5,
            dv,
            Transfer::Flip,
            &Serial,
        );
        assert_eq!(p[0], p0 + v0 * 0.5);
        assert_eq!(v[0], v0 + dv);
    }

    #[test]
    fn midpoint_moves_are_the_same_bits_on_any_number_of_threads() {
        // Many particles in the rotating field (blocks of 256 in each chunk, and chunks that
        // are not multiples of eight, so the AVX2 kernel and the portable tail both run) on one
        // thread and on scoped threads, one per chunk.
        let (grid, faces, centre) = rotating(1.5);
        let tank = Tank::of_grid(&grid, 0.01);
        let n = 20_011;
        let start: Vec<Vec2> = (0..n)
            .map(|k| {
                let a = k as f32 * 0.618;
                centre + Vec2::new(a.cos(), a.sin()) * (0.05 + 0.8 * (k as f32 / n as f32))
            })
            .collect();
        let vel: Vec<Vec2> = start
            .iter()
            .map(|&p| 1.5 * (p - centre).perp() * 1.01)
            .collect();
        let run = |exec: &dyn Fn(&mut [Vec2], &mut [Vec2])| {
            let (mut p, mut v) = (start.clone(), vel.clone());
            exec(&mut p, &mut v);
            (p, v)
        };
        let dv = Vec2::new(0.0, -0.16);
        let serial = |p: &mut [Vec2], v: &mut [Vec2]| {
            advect_midpoint(&grid, &faces, tank, p, v, 0.02, dv, Transfer::Flip, &Serial)
        };
        let threads = |p: &mut [Vec2], v: &mut [Vec2]| {
            let exec = &ScopedThreads;
            advect_midpoint(&grid, &faces, tank, p, v, 0.02, dv, Transfer::Flip, exec)
        };
        let (one, many) = (run(&serial), run(&threads));
        assert!(
            one == many,
            "the moves differ between one thread and several"
        );
        // And each particle moved with the field at its midpoint (exact for a linear field).
        for k in [0, 7, 8, 4_097, n - 1] {
            let mid = start[k] + 0.01 * vel[k];
            let want = start[k] + 1.5 * (mid - centre).perp() * 0.02;
            assert!((one.0[k] - want).length() < 1e-5, "particle {k}");
        }
    }
}
