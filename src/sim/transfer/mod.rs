//! Velocity transfers between particles and the MAC grid, and cell classification.
//!
//! - **Particles to grid**: each particle splats its velocity bilinearly onto the four nearest
//!   `u` faces and the four nearest `v` faces; each face's value is the weight-normalised average
//!   (Zhu & Bridson 2005, *Animating Sand as a Fluid*). With APIC the particle's affine velocity
//!   `C·(x_face − x_p)` is added to what it splats (Jiang et al. 2015).
//! - **Grid to particles**: PIC takes the interpolated grid velocity, FLIP adds the grid's
//!   *change* to the particle's own velocity; `flip_ratio` blends them. APIC takes the PIC
//!   velocity plus the gradient of the interpolant as the new affine matrix.
//!
//! Faces between two air cells carry no information after projection, so the grid-to-particle
//! step only averages over faces next to fluid or solid and renormalises the weights, as Müller's
//! Ten Minute Physics #18 does instead of an explicit extrapolation pass.

mod avx2;
mod cells;
mod merge;
mod to_particles;

pub use cells::classify_cells;
pub use to_particles::grid_to_particles;

use cells::{collect_fluid_cells_on, fill_enclosed_holes_on, reset_types};

use super::parallel::{CHUNKS, Executor, Job, chunk_bounds, split_at_bounds};
use super::{CellType, MacGrid, Transfer};
use glam::{Mat2, Vec2};

/// One chunk's splat accumulators, covering only the grid rows its particles touch.
#[derive(Clone, Debug, Default)]
struct ChunkSplat {
    row0: usize,
    /// `(Σ w·u, Σ w)` per `u` face.
    u: Vec<[f32; 2]>,
    /// `(Σ w·v, Σ w)` per `v` face.
    v: Vec<[f32; 2]>,
    /// `Σ w` per cell centre: the density.
    density: Vec<f32>,
    /// Whether a particle's centre lies in the cell (the cell is fluid unless solid).
    occupied: Vec<bool>,
}

/// A face as the gather reads it: `(known, known·x, known·Δx, 0)`, `known` being 1 for a face
/// next to fluid or solid, `x` the face's velocity and `Δx` its change in the projection.
///
/// The fourth float is padding, so that a face and its right-hand neighbour are 32 bytes that
/// one AVX2 load reads whole ([`avx2`]'s `corner_fields`). With three-float records the pair
/// took a masked load of six floats, which on a Zen 1 host cost half the gather's and the
/// midpoint moves' time (res 200, one core, 2026-12-24: 9.1 → 5.0 ms a step for the gather).
pub(crate) type FaceRecord = [f32; 4];

/// Per-chunk accumulators for the particle-to-grid splats, reused between steps.
///
/// Particles are in hash order (see [`super::particle_hash::sort_particles`]), so each of the
/// [`CHUNKS`] contiguous particle ranges covers a horizontal band of the tank and its
/// accumulator is only that band: merging costs about one grid's worth of additions.
#[derive(Clone, Debug, Default)]
pub struct SplatBuffers {
    chunks: Vec<ChunkSplat>,
    /// Whether the last velocity splat also left the density of these particles in the chunks
    /// (the density stage then only merges it).
    density_ready: bool,
    /// Per-face `(known, u, Δu, 0)` for the gather ([`FaceRecord`]), rebuilt after each
    /// projection.
    u_faces: Vec<FaceRecord>,
    /// Per-face `(known, v, Δv, 0)`.
    v_faces: Vec<FaceRecord>,
    /// Each band's fluid cells while the fluid list is collected in bands.
    lists: Vec<Vec<u32>>,
}

/// The band of grid rows that the bilinear stencils of `positions` touch, as its first row and
/// its length in cells (`(0, 0)` for no particles).
fn band(grid: &MacGrid, positions: &[Vec2]) -> (usize, usize) {
    let (lo, hi) = positions.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| {
        (lo.min(p.y), hi.max(p.y))
    });
    if lo > hi {
        return (0, 0);
    }
    let top = grid.ny - 1;
    let row = |y: f32| ((y * grid.inv_cell_size).max(0.0) as usize).min(top);
    let (first, last) = (row(lo).saturating_sub(1), (row(hi) + 1).min(top));
    (first, (last + 1 - first) * grid.nx)
}

/// Splats particle velocities onto the grid faces, remembers the result for FLIP, enforces the
/// solid boundary velocities, and classifies cells as fluid, air or solid.
///
/// `affine` is read only for [`Transfer::Apic`]; its columns are the gradients of the particle's
/// `u` and `v` velocity components (`x_axis = ∇u`, `y_axis = ∇v`).
pub fn particles_to_grid(
    grid: &mut MacGrid,
    buffers: &mut SplatBuffers,
    positions: &[Vec2],
    velocities: &[Vec2],
    affine: &[Mat2],
    transfer: Transfer,
    exec: &impl Executor,
) {
    let apic = transfer == Transfer::Apic && affine.len() == positions.len();
    let bounds = chunk_bounds(positions.len());
    buffers.chunks.resize_with(CHUNKS, ChunkSplat::default);
    {
        let grid = &*grid;
        let jobs: Vec<Job> = buffers
            .chunks
            .iter_mut()
            .enumerate()
            .map(|(k, acc)| {
                let range = bounds[k]..bounds[k + 1];
                let (pos, vel) = (&positions[range.clone()], &velocities[range.clone()]);
                if apic {
                    let aff = &affine[range];
                    Box::new(move || splat_velocities::<true>(grid, acc, pos, vel, aff)) as Job
                } else {
                    Box::new(move || splat_velocities::<false>(grid, acc, pos, vel, &[])) as Job
                }
            })
            .collect();
        exec.run(jobs);
    }
    buffers.density_ready = true;
    // FLIP's reference is the splatted field *before* the walls act, so the change a wall or a
    // moving obstacle imposes on a face reaches the particles like the pressure's does: the
    // merge writes it beside the grid's velocities.
    merge::merge_velocities(grid, &buffers.chunks, exec);
    grid.enforce_solid_velocities_on(exec);
    let rows = grid.row_bands(exec);
    mark_cell_types(grid, &buffers.chunks, &rows, exec);
    if grid.cut.active() {
        super::cut_faces::wet_cut_cells(grid);
    }
    fill_enclosed_holes_on(grid, &rows, exec);
    collect_fluid_cells_on(grid, &mut buffers.lists, &rows, exec);
}

/// Solid where the grid says solid, fluid where the splat marked a cell occupied (`chunks`),
/// air elsewhere: [`reset_cell_types`](cells::reset_cell_types) and the chunks' marks in one pass, in the bands of rows
/// `rows` on `exec`. A cell's type depends only on its own flags, so any cut gives the same.
fn mark_cell_types(
    grid: &mut MacGrid,
    chunks: &[ChunkSplat],
    rows: &[usize],
    exec: &impl Executor,
) {
    let nx = grid.nx;
    let cuts: Vec<usize> = rows.iter().map(|&r| r * nx).collect();
    let solid = &grid.solid[..];
    let jobs: Vec<Job> = split_at_bounds(&mut grid.cell_type, &cuts)
        .into_iter()
        .zip(&cuts)
        .map(|(types, &at)| {
            Box::new(move || {
                let end = at + types.len();
                reset_types(types, &solid[at..end]);
                for acc in chunks {
                    // The chunk's marks that fall in this band.
                    let from = acc.row0 * nx;
                    let (lo, hi) = (from.max(at), (from + acc.occupied.len()).min(end));
                    if lo >= hi {
                        continue;
                    }
                    let marks = &acc.occupied[lo - from..hi - from];
                    for (t, &o) in types[lo - at..hi - at].iter_mut().zip(marks) {
                        if o && *t == CellType::Air {
                            *t = CellType::Fluid;
                        }
                    }
                }
            }) as Job
        })
        .collect();
    exec.run(jobs);
}

/// Bilinear weights of `f` (grid coordinates, already shifted to the lattice) on its four
/// nodes, with the index of the lower-left node: `(c, [w00, w10, w01, w11])`.
#[inline(always)]
fn bilinear(grid: &MacGrid, fx: f32, fy: f32) -> (usize, [f32; 4]) {
    // Truncation is `floor` for the non-negative coordinates inside the grid (and clamping in
    // integers makes the rest the same); unlike `f32::floor` it needs no libm call on baseline
    // x86-64, and unlike `f32::max`/`min` it carries no NaN handling into the hot loops.
    let (ix, iy) = lower_left(grid, fx, fy);
    let tx = (fx - ix as f32).clamp(0.0, 1.0);
    let ty = (fy - iy as f32).clamp(0.0, 1.0);
    let (sx, sy) = (1.0 - tx, 1.0 - ty);
    (
        ix as usize + iy as usize * grid.nx,
        [sx * sy, tx * sy, sx * ty, tx * ty],
    )
}

/// The lower-left node `(i, j)` of the bilinear stencil of `f` (grid coordinates, shifted to
/// the lattice), as [`bilinear`] picks it.
#[inline(always)]
fn lower_left(grid: &MacGrid, fx: f32, fy: f32) -> (i32, i32) {
    (
        (fx as i32).clamp(0, grid.nx as i32 - 2),
        (fy as i32).clamp(0, grid.ny as i32 - 2),
    )
}

/// Where one particle splats: the cell holding its centre, and the lower-left node and four
/// weights of its `u`-face, `v`-face and cell-centre stencils.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Stencils {
    cell: usize,
    u: (usize, [f32; 4]),
    v: (usize, [f32; 4]),
    d: (usize, [f32; 4]),
}

/// The stencils of the particle at `p` (the portable twin of [`avx2::for_each_stencil`]).
#[inline(always)]
fn stencils(grid: &MacGrid, p: Vec2) -> Stencils {
    let (gx, gy) = (p.x * grid.inv_cell_size, p.y * grid.inv_cell_size);
    // The cell holding the centre, as `MacGrid::cell_of` finds it ([`classify_cells`]).
    let i = (gx as isize).clamp(0, grid.nx as isize - 1) as usize;
    let j = (gy as isize).clamp(0, grid.ny as isize - 1) as usize;
    Stencils {
        cell: i + j * grid.nx,
        u: bilinear(grid, gx, gy - 0.5),
        v: bilinear(grid, gx - 0.5, gy),
        d: bilinear(grid, gx - 0.5, gy - 0.5),
    }
}

/// One chunk's splat into its band accumulator: velocities on the faces and, in the same pass,
/// particle counts on the cell centres (the density), so the particles are read once. The
/// stencils come eight at a time from the AVX2 kernel where the CPU has one; the additions are
/// the same, in the same order, either way.
fn splat_velocities<const APIC: bool>(
    grid: &MacGrid,
    acc: &mut ChunkSplat,
    positions: &[Vec2],
    velocities: &[Vec2],
    affine: &[Mat2],
) {
    let nx = grid.nx;
    let (lo, len) = band(grid, positions);
    acc.row0 = lo;
    for a in [&mut acc.u, &mut acc.v] {
        a.clear();
        a.resize(len, [0.0; 2]);
    }
    acc.density.clear();
    acc.density.resize(len, 0.0);
    acc.occupied.clear();
    acc.occupied.resize(len, false);
    let at = lo * nx;
    // The additions are one inlined function, so that both loops below get them in line
    // rather than a call a particle (a closure called from two places was not inlined).
    let mut add = |k: usize, s: &Stencils| {
        let a = if APIC { affine[k] } else { Mat2::ZERO };
        splat_one::<APIC>(grid, acc, at, positions[k], velocities[k], a, s);
    };
    let done = avx2::for_each_stencil(grid, positions, &mut add);
    for (k, &p) in positions.iter().enumerate().skip(done) {
        add(k, &stencils(grid, p));
    }
}

/// One particle's share of [`splat_velocities`]: at `p` with velocity `vel` (and APIC's affine
/// velocity `a`), through its stencils `s`, into the band accumulator `acc` that starts at cell
/// `at`.
#[inline(always)]
fn splat_one<const APIC: bool>(
    grid: &MacGrid,
    acc: &mut ChunkSplat,
    at: usize,
    p: Vec2,
    vel: Vec2,
    a: Mat2,
    s: &Stencils,
) {
    let (nx, h) = (grid.nx, grid.cell_size);
    acc.occupied[s.cell - at] = true;
    let ((cu, wu), (cv, wv), (cd, wd)) = (s.u, s.v, s.d);
    let (u, v, d) = (
        &mut acc.u[cu - at..cu - at + nx + 2],
        &mut acc.v[cv - at..cv - at + nx + 2],
        &mut acc.density[cd - at..cd - at + nx + 2],
    );
    let (mut du, mut dv) = ([vel.x; 4], [vel.y; 4]);
    if APIC {
        // The stencils' lower-left nodes as `(i, j)`, found again from the position rather
        // than by dividing the indices by `nx` (eight integer divisions a particle).
        let (gx, gy) = (p.x * grid.inv_cell_size, p.y * grid.inv_cell_size);
        let (iu, ju) = lower_left(grid, gx, gy - 0.5);
        let (iv, jv) = lower_left(grid, gx - 0.5, gy);
        debug_assert_eq!(cu, iu as usize + ju as usize * nx);
        debug_assert_eq!(cv, iv as usize + jv as usize * nx);
        for (n, (di, dj)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
            let node = Vec2::new((iu + di) as f32, (ju + dj) as f32 + 0.5) * h;
            du[n] += a.x_axis.dot(node - p);
            let node = Vec2::new((iv + di) as f32 + 0.5, (jv + dj) as f32) * h;
            dv[n] += a.y_axis.dot(node - p);
        }
    }
    add_pairs(u, nx, wu, du);
    add_pairs(v, nx, wv, dv);
    add_weights(d, nx, wd);
}

/// Adds `(w·value, w)` of the four corners of a bilinear stencil to the face accumulators `acc`
/// (lower-left node first, `nx` nodes a row): per corner, `acc[o][0] += w·value` and
/// `acc[o][1] += w`.
///
/// The two corners of a row are four adjacent floats, so on x86-64 each row is one SSE2
/// read-modify-write (every x86-64 has SSE2) instead of four scalar ones: the same additions of
/// the same products (`w·1` is `w`), so the same result as the portable loop.
#[inline(always)]
fn add_pairs(acc: &mut [[f32; 2]], nx: usize, w: [f32; 4], value: [f32; 4]) {
    assert!(acc.len() >= nx + 2);
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        let ptr = acc.as_mut_ptr() as *mut f32;
        // SAFETY: SSE2 is part of the x86-64 baseline; the corners are `acc[0..2]` and
        // `acc[nx..nx + 2]`, inside `acc` (asserted), four floats each.
        unsafe {
            for (row, n) in [(0, 0), (2 * nx, 2)] {
                let at = ptr.add(row);
                let weights = _mm_setr_ps(w[n], w[n], w[n + 1], w[n + 1]);
                let values = _mm_setr_ps(value[n], 1.0, value[n + 1], 1.0);
                let sum = _mm_add_ps(_mm_loadu_ps(at), _mm_mul_ps(weights, values));
                _mm_storeu_ps(at, sum);
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for (n, o) in [0, 1, nx, nx + 1].into_iter().enumerate() {
        acc[o][0] += w[n] * value[n];
        acc[o][1] += w[n];
    }
}

/// Adds the four weights of a bilinear stencil to the accumulators `acc` (lower-left node first,
/// `nx` nodes a row): `acc[o] += w`, a row's two corners in one SSE2 read-modify-write of two
/// floats, as [`add_pairs`] does for the faces (the same additions, so the same result).
#[inline(always)]
fn add_weights(acc: &mut [f32], nx: usize, w: [f32; 4]) {
    assert!(acc.len() >= nx + 2);
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        let ptr = acc.as_mut_ptr();
        // SAFETY: SSE2 is part of the x86-64 baseline; the corners are `acc[0..2]` and
        // `acc[nx..nx + 2]`, inside `acc` (asserted), two floats each.
        unsafe {
            for (row, n) in [(0, 0), (nx, 2)] {
                let at = ptr.add(row) as *mut __m128i;
                let old = _mm_castsi128_ps(_mm_loadl_epi64(at));
                let sum = _mm_add_ps(old, _mm_setr_ps(w[n], w[n + 1], 0.0, 0.0));
                _mm_storel_epi64(at, _mm_castps_si128(sum));
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for (n, o) in [0, 1, nx, nx + 1].into_iter().enumerate() {
        acc[o] += w[n];
    }
}

/// Splats particle counts onto the cell centres, in chunks like the velocity splat; returns the
/// density per cell through `out` (particles per cell).
pub fn splat_density(
    grid: &MacGrid,
    buffers: &mut SplatBuffers,
    positions: &[Vec2],
    out: &mut [f32],
    exec: &impl Executor,
) {
    let bounds = chunk_bounds(positions.len());
    buffers.chunks.resize_with(CHUNKS, ChunkSplat::default);
    if !std::mem::take(&mut buffers.density_ready) {
        let jobs: Vec<Job> = buffers
            .chunks
            .iter_mut()
            .enumerate()
            .map(|(k, acc)| {
                let pos = &positions[bounds[k]..bounds[k + 1]];
                Box::new(move || {
                    let (lo, len) = band(grid, pos);
                    acc.row0 = lo;
                    acc.density.clear();
                    acc.density.resize(len, 0.0);
                    let at = lo * grid.nx;
                    for &p in pos {
                        let (gx, gy) = (p.x * grid.inv_cell_size, p.y * grid.inv_cell_size);
                        let (c, w) = bilinear(grid, gx - 0.5, gy - 0.5);
                        for (o, w) in [0, 1, grid.nx, grid.nx + 1].into_iter().zip(w) {
                            acc.density[c + o - at] += w;
                        }
                    }
                }) as Job
            })
            .collect();
        exec.run(jobs);
    }
    out.fill(0.0);
    for acc in &buffers.chunks {
        let at = acc.row0 * grid.nx;
        for (d, s) in out[at..at + acc.density.len()].iter_mut().zip(&acc.density) {
            *d += s;
        }
    }
}

#[cfg(test)]
mod tests;
