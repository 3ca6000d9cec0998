//! Grid to particles: the PIC/FLIP blend from packed face records (with an AVX2 kernel where
//! the CPU has one, [`super::avx2`]), and the APIC gather.

use super::super::parallel::{Executor, Job, chunk_bounds, split_at_bounds};
use super::super::{CellType, MacGrid, Transfer};
use super::{SplatBuffers, avx2, bilinear};
use glam::{Mat2, Vec2};

const U_OFFSET: Vec2 = Vec2::new(0.0, 0.5);
const V_OFFSET: Vec2 = Vec2::new(0.5, 0.0);

/// Interpolates one velocity component at `p` over the faces that carry information, returning
/// `(value, change since projection, gradient)`, or `None` if no face around `p` does. The
/// gradient is only computed when `GRADIENT` is set (APIC).
#[inline]
fn gather<const GRADIENT: bool>(
    grid: &MacGrid,
    p: Vec2,
    offset: Vec2,
    neighbour: usize,
    field: &[f32],
    prev: &[f32],
) -> Option<(f32, f32, Vec2)> {
    let (idx, w, grad) = grid.stencil_with_gradient(p, offset);
    let (mut ws, mut value, mut delta) = (0.0f32, 0.0f32, 0.0f32);
    let (mut gw, mut gv) = (Vec2::ZERO, Vec2::ZERO);
    for k in 0..4 {
        let c = idx[k];
        let known =
            grid.cell_type[c] != CellType::Air || grid.cell_type[c - neighbour] != CellType::Air;
        if known {
            ws += w[k];
            value += w[k] * field[c];
            delta += w[k] * (field[c] - prev[c]);
            if GRADIENT {
                gw += grad[k];
                gv += grad[k] * field[c];
            }
        }
    }
    if ws <= 0.0 {
        return None;
    }
    let value = value / ws;
    // Gradient of the renormalised interpolant Σwᵢuᵢ / Σwᵢ.
    let gradient = if GRADIENT {
        (gv - gw * value) / ws
    } else {
        Vec2::ZERO
    };
    Some((value, delta / ws, gradient))
}

/// Moves the projected grid velocities back to the particles.
///
/// With [`Transfer::Flip`], `v ← (1 − α)·v_PIC + α·(v + Δv_grid)` for `α = flip_ratio`. With
/// [`Transfer::Apic`], `v ← v_PIC` and `affine ← ∇v_grid`. Each particle is independent, so the
/// chunks run in parallel.
#[expect(
    clippy::too_many_arguments,
    reason = "the grid, its gather scratch, three particle slices and the transfer's settings"
)]
pub fn grid_to_particles(
    grid: &MacGrid,
    buffers: &mut SplatBuffers,
    positions: &[Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
    transfer: Transfer,
    flip_ratio: f32,
    exec: &impl Executor,
) {
    let n = positions.len();
    let apic = transfer == Transfer::Apic && affine.len() == n;
    let bounds = chunk_bounds(n);
    if !apic {
        pack_faces(grid, buffers);
        let faces = (&buffers.u_faces[..], &buffers.v_faces[..]);
        let jobs: Vec<Job> = split_at_bounds(velocities, &bounds)
            .into_iter()
            .enumerate()
            .map(|(k, vel)| {
                let pos = &positions[bounds[k]..bounds[k + 1]];
                Box::new(move || gather_flip(grid, faces, pos, vel, flip_ratio)) as Job
            })
            .collect();
        exec.run(jobs);
        return;
    }
    let jobs: Vec<Job> = split_at_bounds(velocities, &bounds)
        .into_iter()
        .zip(split_at_bounds(affine, &bounds))
        .enumerate()
        .map(|(k, (vel, aff))| {
            let pos = &positions[bounds[k]..bounds[k + 1]];
            Box::new(move || gather_apic(grid, pos, vel, aff)) as Job
        })
        .collect();
    exec.run(jobs);
}

/// Packs each face as `(known, known·u, known·(u − u_prev))`, `known` being 1 for a face next
/// to fluid or solid: the gather then reads one 12-byte record a face, with no branches on the
/// cell types.
fn pack_faces(grid: &MacGrid, buffers: &mut SplatBuffers) {
    let nx = grid.nx;
    let n = grid.len();
    let t = &grid.cell_type;
    for (faces, field, prev, step) in [
        (&mut buffers.u_faces, &grid.u, &grid.u_prev, 1),
        (&mut buffers.v_faces, &grid.v, &grid.v_prev, nx),
    ] {
        faces.clear();
        faces.extend((0..n).map(|c| {
            let known = t[c] != CellType::Air || (c >= step && t[c - step] != CellType::Air);
            if known {
                [1.0, field[c], field[c] - prev[c]]
            } else {
                [0.0; 3]
            }
        }));
    }
}

/// `(Σ w·known·x, Σ w·known·Δx) / Σ w·known` over a face record stencil, if any face is known.
#[inline(always)]
fn gather_faces(faces: &[[f32; 3]], c: usize, nx: usize, w: [f32; 4]) -> Option<(f32, f32)> {
    let f = [faces[c], faces[c + 1], faces[c + nx], faces[c + nx + 1]];
    let (mut ws, mut value, mut delta) = (0.0f32, 0.0f32, 0.0f32);
    for k in 0..4 {
        ws += w[k] * f[k][0];
        value += w[k] * f[k][1];
        delta += w[k] * f[k][2];
    }
    (ws > 0.0).then(|| (value / ws, delta / ws))
}

/// The PIC/FLIP gather of one chunk from the packed faces: eight particles at a time with AVX2
/// where the CPU has it (bit-identical to the portable loop, which does the rest).
fn gather_flip(
    grid: &MacGrid,
    faces: (&[[f32; 3]], &[[f32; 3]]),
    positions: &[Vec2],
    velocities: &mut [Vec2],
    flip_ratio: f32,
) {
    let done = avx2::gather(grid, faces, positions, velocities, flip_ratio);
    gather_flip_portable(
        grid,
        faces,
        &positions[done..],
        &mut velocities[done..],
        flip_ratio,
    );
}

/// The PIC/FLIP gather, one particle at a time: the reference the AVX2 kernel matches.
pub(super) fn gather_flip_portable(
    grid: &MacGrid,
    (u_faces, v_faces): (&[[f32; 3]], &[[f32; 3]]),
    positions: &[Vec2],
    velocities: &mut [Vec2],
    flip_ratio: f32,
) {
    let nx = grid.nx;
    for (&p, vel) in positions.iter().zip(velocities.iter_mut()) {
        let (gx, gy) = (p.x * grid.inv_cell_size, p.y * grid.inv_cell_size);
        let (cu, wu) = bilinear(grid, gx, gy - 0.5);
        let (cv, wv) = bilinear(grid, gx - 0.5, gy);
        if let Some((pic, delta)) = gather_faces(u_faces, cu, nx, wu) {
            vel.x = (1.0 - flip_ratio) * pic + flip_ratio * (vel.x + delta);
        }
        if let Some((pic, delta)) = gather_faces(v_faces, cv, nx, wv) {
            vel.y = (1.0 - flip_ratio) * pic + flip_ratio * (vel.y + delta);
        }
    }
}

/// The APIC gather of one chunk: the PIC velocity and the interpolant's gradient.
fn gather_apic(grid: &MacGrid, positions: &[Vec2], velocities: &mut [Vec2], affine: &mut [Mat2]) {
    let nx = grid.nx;
    for ((&p, vel), c) in positions.iter().zip(velocities).zip(affine) {
        let gu = gather::<true>(grid, p, U_OFFSET, 1, &grid.u, &grid.u_prev);
        let gv = gather::<true>(grid, p, V_OFFSET, nx, &grid.v, &grid.v_prev);
        *c = Mat2::ZERO;
        if let Some((value, _, gradient)) = gu {
            vel.x = value;
            c.x_axis = gradient;
        }
        if let Some((value, _, gradient)) = gv {
            vel.y = value;
            c.y_axis = gradient;
        }
    }
}
