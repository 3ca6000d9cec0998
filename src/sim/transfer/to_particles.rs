//! Grid to particles: the PIC/FLIP blend and the APIC gather, both from packed face records
//! and both with an AVX2 kernel where the CPU has one ([`super::avx2`]).

use super::super::advection::Flow;
use super::super::parallel::{CHUNKS, Executor, Job, chunk_bounds, split_at_bounds};
use super::super::{CellType, MacGrid, Transfer};
use super::{FaceRecord, SplatBuffers, avx2, bilinear};
use glam::{Mat2, Vec2};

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
    pack_faces(grid, buffers, exec);
    let faces = (&buffers.u_faces[..], &buffers.v_faces[..]);
    if !apic {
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
            Box::new(move || gather_apic(grid, faces, pos, vel, aff)) as Job
        })
        .collect();
    exec.run(jobs);
}

/// Packs each face as `(known, known·u, known·(u − u_prev))`, `known` being 1 for a face next
/// to fluid or solid: the gather then reads one 16-byte record a face ([`FaceRecord`]), with no
/// branches on the cell types. Both grids are packed in [`CHUNKS`] ranges of cells on `exec` (2.3 MB of records
/// a sub-step at res 200); each record depends only on its own face, so any cut gives the same.
fn pack_faces(grid: &MacGrid, buffers: &mut SplatBuffers, exec: &impl Executor) {
    let (nx, n) = (grid.nx, grid.len());
    let t = &grid.cell_type[..];
    let bounds = chunk_bounds(n);
    let mut jobs: Vec<Job> = Vec::with_capacity(2 * CHUNKS);
    for (faces, field, prev, step) in [
        (&mut buffers.u_faces, &grid.u[..], &grid.u_prev[..], 1),
        (&mut buffers.v_faces, &grid.v[..], &grid.v_prev[..], nx),
    ] {
        faces.resize(n, [0.0; 4]);
        for (k, out) in split_at_bounds(faces, &bounds).into_iter().enumerate() {
            let first = bounds[k];
            jobs.push(Box::new(move || {
                for (i, record) in out.iter_mut().enumerate() {
                    let c = first + i;
                    let known =
                        t[c] != CellType::Air || (c >= step && t[c - step] != CellType::Air);
                    *record = if known {
                        [1.0, field[c], field[c] - prev[c], 0.0]
                    } else {
                        [0.0; 4]
                    };
                }
            }));
        }
    }
    exec.run(jobs);
}

/// `(Σ w·known·x, Σ w·known·Δx) / Σ w·known` over a face record stencil, if any face is known.
#[inline(always)]
fn gather_faces(faces: &[FaceRecord], c: usize, nx: usize, w: [f32; 4]) -> Option<(f32, f32)> {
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
    faces: (&[FaceRecord], &[FaceRecord]),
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
    (u_faces, v_faces): (&[FaceRecord], &[FaceRecord]),
    positions: &[Vec2],
    velocities: &mut [Vec2],
    flip_ratio: f32,
) {
    for (&p, vel) in positions.iter().zip(velocities.iter_mut()) {
        let [u, v] = gather_at(grid, (u_faces, v_faces), p);
        if let Some((pic, delta)) = u {
            vel.x = (1.0 - flip_ratio) * pic + flip_ratio * (vel.x + delta);
        }
        if let Some((pic, delta)) = v {
            vel.y = (1.0 - flip_ratio) * pic + flip_ratio * (vel.y + delta);
        }
    }
}

/// [`gather_faces`] of both velocity components at `p`: `(value, change)` of `u` and of `v`,
/// each where a face around `p` is known.
#[inline(always)]
fn gather_at(
    grid: &MacGrid,
    (u_faces, v_faces): (&[FaceRecord], &[FaceRecord]),
    p: Vec2,
) -> [Option<(f32, f32)>; 2] {
    let (gx, gy) = (p.x * grid.inv_cell_size, p.y * grid.inv_cell_size);
    let (cu, wu) = bilinear(grid, gx, gy - 0.5);
    let (cv, wv) = bilinear(grid, gx - 0.5, gy);
    [
        gather_faces(u_faces, cu, grid.nx, wu),
        gather_faces(v_faces, cv, grid.nx, wv),
    ]
}

/// `(value, gradient)` of the renormalised interpolant `Σ w·known·x / Σ w·known` over a face
/// record stencil with weight gradients `grad`, if any face is known (APIC's gather). A face
/// that is not known adds exact zeros, so this is the sum over the known faces alone.
#[inline(always)]
fn gather_faces_apic(
    faces: &[FaceRecord],
    c: usize,
    nx: usize,
    w: [f32; 4],
    grad: [Vec2; 4],
) -> Option<(f32, Vec2)> {
    let f = [faces[c], faces[c + 1], faces[c + nx], faces[c + nx + 1]];
    let (mut ws, mut value) = (0.0f32, 0.0f32);
    let (mut gw, mut gv) = (Vec2::ZERO, Vec2::ZERO);
    for k in 0..4 {
        ws += w[k] * f[k][0];
        value += w[k] * f[k][1];
        gw += grad[k] * f[k][0];
        gv += grad[k] * f[k][1];
    }
    if ws <= 0.0 {
        return None;
    }
    let value = value / ws;
    // Gradient of Σwᵢuᵢ / Σwᵢ.
    Some((value, (gv - gw * value) / ws))
}

/// The APIC gather of one chunk from the packed faces: eight particles at a time with AVX2
/// where the CPU has it (bit-identical to the portable loop, which does the rest).
fn gather_apic(
    grid: &MacGrid,
    faces: (&[FaceRecord], &[FaceRecord]),
    positions: &[Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
) {
    let done = avx2::gather_apic(grid, faces, positions, velocities, affine);
    gather_apic_portable(
        grid,
        faces,
        &positions[done..],
        &mut velocities[done..],
        &mut affine[done..],
    );
}

/// The APIC gather, one particle at a time: the PIC velocity and the interpolant's gradient
/// (the reference the AVX2 kernel matches).
pub(super) fn gather_apic_portable(
    grid: &MacGrid,
    (u_faces, v_faces): (&[FaceRecord], &[FaceRecord]),
    positions: &[Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
) {
    let nx = grid.nx;
    for ((&p, vel), c) in positions.iter().zip(velocities).zip(affine) {
        let (cu, wu, du) = grid.stencil_with_gradient(p, Vec2::new(0.0, 0.5));
        let (cv, wv, dv) = grid.stencil_with_gradient(p, Vec2::new(0.5, 0.0));
        let (cu, cv) = (cu[0], cv[0]);
        *c = Mat2::ZERO;
        if let Some((value, gradient)) = gather_faces_apic(u_faces, cu, nx, wu, du) {
            vel.x = value;
            c.x_axis = gradient;
        }
        if let Some((value, gradient)) = gather_faces_apic(v_faces, cv, nx, wv, dv) {
            vel.y = value;
            c.y_axis = gradient;
        }
    }
}

impl SplatBuffers {
    /// Whether the faces the last gather packed belong to `grid` (a grid of the same size):
    /// false before the first gather and after a resize.
    pub fn has_packed_faces(&self, grid: &MacGrid) -> bool {
        self.u_faces.len() == grid.len() && self.v_faces.len() == grid.len()
    }

    /// Forgets the packed faces, so that the next sub-step moves its particles by Euler: for a
    /// sub-step that runs no gather, after which they would be stale.
    pub fn clear_packed_faces(&mut self) {
        self.u_faces.clear();
        self.v_faces.clear();
    }

    /// The packed faces' velocities and known flags ([`Flow`]; empty before the first gather),
    /// for a snapshot.
    pub fn flow(&self) -> Flow {
        let mut flow = Flow::default();
        for (u, v) in self.u_faces.iter().zip(&self.v_faces) {
            flow.u.push(u[1]);
            flow.v.push(v[1]);
            flow.known
                .push((u[0] > 0.0) as u8 | ((v[0] > 0.0) as u8) << 1);
        }
        flow
    }

    /// Packs `flow` as the gather would have (with no change on any face: only the gather
    /// reads that, and it packs its own first). A flow that does not fit `grid` leaves nothing
    /// packed, so the next sub-step moves its particles by Euler.
    pub fn restore_flow(&mut self, grid: &MacGrid, flow: &Flow) {
        self.u_faces.clear();
        self.v_faces.clear();
        let n = grid.len();
        if flow.u.len() != n || flow.v.len() != n || flow.known.len() != n {
            return;
        }
        for ((&u, &v), &k) in flow.u.iter().zip(&flow.v).zip(&flow.known) {
            let record = |bit: u8, x: f32| {
                if k & bit != 0 {
                    [1.0, x, 0.0, 0.0]
                } else {
                    [0.0; 4]
                }
            };
            self.u_faces.push(record(1, u));
            self.v_faces.push(record(2, v));
        }
    }

    /// The grid velocity at each of `points` as the last gather saw it, written over `out`:
    /// each component interpolated bilinearly over its known faces and renormalised, as the PIC
    /// part of the gather is; a component without a known face around its point keeps `out`'s.
    /// Eight points at a time with AVX2 where the CPU has it (the same bits). Needs
    /// [`Self::has_packed_faces`].
    pub fn grid_velocities(&self, grid: &MacGrid, points: &[Vec2], out: &mut [Vec2]) {
        let faces = (&self.u_faces[..], &self.v_faces[..]);
        let done = avx2::sample(grid, faces, points, out);
        for (&p, o) in points[done..].iter().zip(&mut out[done..]) {
            *o = self.grid_velocity(grid, p, *o);
        }
    }

    /// [`Self::grid_velocities`] of one point, `fallback` for a component without a known face.
    #[inline]
    pub fn grid_velocity(&self, grid: &MacGrid, p: Vec2, fallback: Vec2) -> Vec2 {
        let [u, v] = gather_at(grid, (&self.u_faces, &self.v_faces), p);
        Vec2::new(
            u.map_or(fallback.x, |(u, _)| u),
            v.map_or(fallback.y, |(v, _)| v),
        )
    }
}
