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
mod merge;
mod to_particles;

pub use to_particles::grid_to_particles;

use super::parallel::{CHUNKS, Executor, Job, Serial, chunk_bounds, split_at_bounds};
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
    /// Per-face `(known, u, Δu)` for the gather, rebuilt after each projection.
    u_faces: Vec<[f32; 3]>,
    /// Per-face `(known, v, Δv)`.
    v_faces: Vec<[f32; 3]>,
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
    fill_enclosed_holes_on(grid, &rows, exec);
    collect_fluid_cells_on(grid, &mut buffers.lists, &rows, exec);
}

/// Solid where the grid says solid, fluid where the splat marked a cell occupied (`chunks`),
/// air elsewhere: [`reset_cell_types`] and the chunks' marks in one pass, in the bands of rows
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
    let h = grid.cell_size;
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
    let mut add = |k: usize, s: &Stencils| {
        let (p, vel) = (positions[k], velocities[k]);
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
            let a = affine[k];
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
    };
    let done = avx2::for_each_stencil(grid, positions, &mut add);
    for (k, &p) in positions.iter().enumerate().skip(done) {
        add(k, &stencils(grid, p));
    }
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

/// Solid where the grid says solid, fluid where a particle sits, air elsewhere; fills
/// [`MacGrid::fluid_cells`]. ([`particles_to_grid`] does the same from the cells its splat
/// marked, without a second pass over the particles.)
pub fn classify_cells(grid: &mut MacGrid, positions: &[Vec2]) {
    reset_cell_types(grid);
    for &p in positions {
        let (i, j) = grid.cell_of(p);
        let c = grid.index(i, j);
        if grid.cell_type[c] == CellType::Air {
            grid.cell_type[c] = CellType::Fluid;
        }
    }
    fill_enclosed_holes(grid);
    collect_fluid_cells(grid);
}

/// Makes fluid every air cell that has no air neighbour and at least three fluid ones: a hole
/// one cell wide inside the water, where no particle centre happened to fall this step.
///
/// Such a cell would be free surface, `p = 0` inside water under pressure, and the water
/// around it would rush in. By a wall it happens every few steps, because the splat there
/// holds fewer particles per cell (the slosh tank's column by its right wall about 60% of the
/// rest density at res 200): the implosions shot single particles at 1–2 m/s out of a flow of
/// 0.2 m/s and tore the surface by that wall. A cell open to the air on any side, or with fluid
/// on fewer than three sides (the end of a slot that water has not reached), stays air.
///
/// A filled cell has no air neighbour, so no other candidate is next to it: the pass gives the
/// same result in any order, and a row may be decided from its neighbours as they stood before
/// it or after. Each stretch of a row is decided branch-free into a buffer and copied back, so
/// the loop runs in vector registers (it scans every cell, about 72,000 at res 200, each
/// sub-step: 107 µs cell by cell with branches).
fn fill_enclosed_holes(grid: &mut MacGrid) {
    fill_enclosed_holes_on(grid, &[0, grid.ny], &Serial);
}

/// [`fill_enclosed_holes`] in the bands of rows `rows` on `exec`: each band decides its rows
/// but its first while the bands' first rows stay as they are, then the first rows are decided
/// on the calling thread. The pass gives the same result in any order, so the same as one
/// band.
fn fill_enclosed_holes_on(grid: &mut MacGrid, rows: &[usize], exec: &impl Executor) {
    let (nx, ny) = (grid.nx, grid.ny);
    if nx < 3 || ny < 3 {
        return;
    }
    let t = &mut grid.cell_type;
    let bands = rows.len() - 1;
    if bands < 2 || rows.windows(2).any(|w| w[1] < w[0] + 2) {
        for j in 1..ny - 1 {
            fill_row_of(t, nx, j);
        }
        return;
    }
    // Each band as its first row (kept in the first phase) and the rest, its body.
    let mut cuts = Vec::with_capacity(2 * bands + 1);
    for &r in &rows[..bands] {
        cuts.extend([r * nx, (r + 1) * nx]);
    }
    cuts.push(ny * nx);
    let mut pieces = split_at_bounds(t, &cuts).into_iter();
    let (mut firsts, mut bodies) = (Vec::with_capacity(bands), Vec::with_capacity(bands));
    while let (Some(first), Some(body)) = (pieces.next(), pieces.next()) {
        firsts.push(&*first);
        bodies.push(body);
    }
    let firsts = &firsts;
    let jobs: Vec<Job> = bodies
        .into_iter()
        .enumerate()
        .map(|(k, body)| {
            Box::new(move || {
                let body_rows = body.len() / nx;
                for r in 0..body_rows {
                    // Rows 0 and ny − 1 are the tank's walls.
                    if rows[k] + 1 + r > ny - 2 {
                        break;
                    }
                    let (before, rest) = body.split_at_mut(r * nx);
                    let (row, after) = rest.split_at_mut(nx);
                    let below = if r == 0 {
                        firsts[k]
                    } else {
                        &before[(r - 1) * nx..]
                    };
                    let above = if after.is_empty() {
                        firsts[k + 1]
                    } else {
                        &after[..nx]
                    };
                    fill_row(below, row, above);
                }
            }) as Job
        })
        .collect();
    exec.run(jobs);
    for &j in &rows[1..bands] {
        fill_row_of(&mut grid.cell_type, nx, j);
    }
}

/// [`fill_row`] on row `j` of the cell types `t` (`nx` a row), between its neighbours.
fn fill_row_of(t: &mut [CellType], nx: usize, j: usize) {
    let (below, rest) = t.split_at_mut(j * nx);
    let (row, above) = rest.split_at_mut(nx);
    fill_row(&below[(j - 1) * nx..], row, &above[..nx]);
}

/// Fills the enclosed holes among the inner cells of `row`, between the rows `below` and
/// `above` (at least as long): each stretch of cells is decided from the row as it stands
/// into a buffer and copied back.
fn fill_row(below: &[CellType], row: &mut [CellType], above: &[CellType]) {
    const STRETCH: usize = 128;
    let nx = row.len();
    let mut out = [CellType::Air; STRETCH];
    let mut c0 = 1;
    while c0 < nx - 1 {
        let len = (nx - 1 - c0).min(STRETCH);
        {
            let (centre, l, r) = (
                &row[c0..c0 + len],
                &row[c0 - 1..c0 - 1 + len],
                &row[c0 + 1..c0 + 1 + len],
            );
            let (d, u) = (&below[c0..c0 + len], &above[c0..c0 + len]);
            for k in 0..len {
                let fluid = |x: CellType| u8::from(x == CellType::Fluid);
                let air = |x: CellType| x == CellType::Air;
                let wet = fluid(l[k]) + fluid(r[k]) + fluid(d[k]) + fluid(u[k]);
                let open = air(l[k]) | air(r[k]) | air(d[k]) | air(u[k]);
                let fill = air(centre[k]) & (wet >= 3) & !open;
                out[k] = if fill { CellType::Fluid } else { centre[k] };
            }
        }
        row[c0..c0 + len].copy_from_slice(&out[..len]);
        c0 += len;
    }
}

/// Solid where the grid says solid, air elsewhere.
fn reset_cell_types(grid: &mut MacGrid) {
    reset_types(&mut grid.cell_type, &grid.solid);
}

/// Solid where `solid` says so, air elsewhere, cell by cell.
fn reset_types(types: &mut [CellType], solid: &[bool]) {
    for (t, &s) in types.iter_mut().zip(solid) {
        *t = if s { CellType::Solid } else { CellType::Air };
    }
}

/// Lists the fluid cells in index order.
fn collect_fluid_cells(grid: &mut MacGrid) {
    collect_fluid_cells_on(grid, &mut Vec::new(), &[0, grid.ny], &Serial);
}

/// [`collect_fluid_cells`] in the bands of rows `rows` on `exec`: each band lists its own
/// cells into one of `lists`, and the lists are joined in band order, so the list is the same
/// on any executor.
fn collect_fluid_cells_on(
    grid: &mut MacGrid,
    lists: &mut Vec<Vec<u32>>,
    rows: &[usize],
    exec: &impl Executor,
) {
    let nx = grid.nx;
    let bands = rows.len() - 1;
    lists.resize_with(bands, Vec::new);
    let types = &grid.cell_type[..];
    let jobs: Vec<Job> = lists
        .iter_mut()
        .zip(rows.windows(2))
        .map(|(list, w)| {
            let (from, to) = (w[0] * nx, w[1] * nx);
            Box::new(move || {
                list.clear();
                for (k, &t) in types[from..to].iter().enumerate() {
                    if t == CellType::Fluid {
                        list.push((from + k) as u32);
                    }
                }
            }) as Job
        })
        .collect();
    exec.run(jobs);
    grid.fluid_cells.clear();
    for list in lists.iter() {
        grid.fluid_cells.extend_from_slice(list);
    }
}

#[cfg(test)]
mod tests {
    use super::super::parallel::{ScopedThreads, Serial};
    use super::*;

    fn splat(
        grid: &mut MacGrid,
        positions: &[Vec2],
        velocities: &[Vec2],
        affine: &[Mat2],
        transfer: Transfer,
    ) {
        particles_to_grid(
            grid,
            &mut SplatBuffers::default(),
            positions,
            velocities,
            affine,
            transfer,
            &Serial,
        );
    }

    fn block(grid: &MacGrid, spacing: f32) -> Vec<Vec2> {
        let mut out = Vec::new();
        let (lo, hi) = (grid.interior_min() + spacing * 0.5, grid.interior_max());
        let mut y = lo.y;
        while y < hi.y {
            let mut x = lo.x;
            while x < hi.x {
                out.push(Vec2::new(x, y));
                x += spacing;
            }
            y += spacing;
        }
        out
    }

    #[test]
    fn uniform_flow_survives_the_round_trip_with_any_transfer() {
        let mut grid = MacGrid::new(16, 16, 0.1);
        let positions = block(&grid, 0.05);
        let flow = Vec2::new(0.3, -0.2);
        for transfer in [Transfer::Flip, Transfer::Apic] {
            for flip_ratio in [0.0, 0.9, 1.0] {
                let mut velocities = vec![flow; positions.len()];
                let mut affine = vec![Mat2::ZERO; positions.len()];
                splat(&mut grid, &positions, &velocities, &affine, transfer);
                // Only interior faces away from walls carry the flow; walls carry zero.
                let c = grid.index(8, 8);
                assert!((grid.u[c] - flow.x).abs() < 1e-5);
                assert!((grid.v[c] - flow.y).abs() < 1e-5);
                grid_to_particles(
                    &grid,
                    &mut SplatBuffers::default(),
                    &positions,
                    &mut velocities,
                    &mut affine,
                    transfer,
                    flip_ratio,
                    &Serial,
                );
                let mid = positions
                    .iter()
                    .position(|p| p.distance(Vec2::splat(0.8)) < 0.04)
                    .unwrap();
                assert!(
                    (velocities[mid] - flow).length() < 1e-4,
                    "{transfer:?} {flip_ratio}: {}",
                    velocities[mid]
                );
            }
        }
    }

    #[test]
    fn splat_marks_the_same_fluid_cells_as_a_separate_classification() {
        let mut grid = MacGrid::new(40, 30, 0.1);
        let wall = grid.index(12, 7);
        grid.solid[wall] = true;
        // A scattered, unsorted set, so every chunk's band overlaps the others.
        let positions: Vec<Vec2> = (0..3000u32)
            .map(|k| {
                let a = (k as f32 * 0.618_034).fract();
                let b = (k as f32 * 0.414_214).fract();
                Vec2::new(0.05 + a * 3.9, 0.05 + b * 2.9)
            })
            .collect();
        let velocities = vec![Vec2::ZERO; positions.len()];
        splat(&mut grid, &positions, &velocities, &[], Transfer::Flip);
        let (types, cells) = (grid.cell_type.clone(), grid.fluid_cells.clone());
        classify_cells(&mut grid, &positions);
        assert_eq!(types, grid.cell_type);
        assert_eq!(cells, grid.fluid_cells);
        assert_eq!(types[wall], CellType::Solid);
        assert!(cells.len() > 500, "{} fluid cells", cells.len());
    }

    #[test]
    fn a_one_cell_hole_inside_the_water_is_fluid_but_a_slot_or_the_surface_stays_air() {
        // One particle per cell over rows 1–6 of a 12 × 10 tank, except for (5, 3) inside the
        // water, (1, 2) against the left wall, the end of a slot cut into the floor at (8, 1)
        // (walls beside it), and (3, 6) in the top row, open to the air above.
        let mut grid = MacGrid::new(12, 10, 0.1);
        for c in [grid.index(7, 1), grid.index(9, 1)] {
            grid.solid[c] = true;
        }
        let (hole, by_wall, slot, top) = ((5, 3), (1, 2), (8, 1), (3, 6));
        let mut positions = Vec::new();
        for j in 1..=6 {
            for i in 1..11 {
                if [hole, by_wall, slot, top].contains(&(i, j)) || (j == 1 && (i == 7 || i == 9)) {
                    continue;
                }
                positions.push(Vec2::new((i as f32 + 0.5) * 0.1, (j as f32 + 0.5) * 0.1));
            }
        }
        classify_cells(&mut grid, &positions);
        let t = |(i, j): (usize, usize)| grid.cell_type[grid.index(i, j)];
        assert_eq!(t(hole), CellType::Fluid, "hole inside the water");
        assert_eq!(t(by_wall), CellType::Fluid, "hole against the wall");
        assert_eq!(
            t(slot),
            CellType::Air,
            "a slot's end, fluid on one side only"
        );
        assert_eq!(t(top), CellType::Air, "open to the air above");
        assert!(grid.fluid_cells.contains(&(grid.index(5, 3) as u32)));
        // The splat classifies the same way.
        let mut splatted = MacGrid::new(12, 10, 0.1);
        splatted.solid = grid.solid.clone();
        let velocities = vec![Vec2::ZERO; positions.len()];
        splat(&mut splatted, &positions, &velocities, &[], Transfer::Flip);
        assert_eq!(splatted.cell_type, grid.cell_type);
    }

    #[test]
    fn filling_holes_stretch_by_stretch_matches_deciding_every_cell_from_the_old_types() {
        // Random types (half fluid, a quarter each air and solid) on a grid wider than a stretch.
        let (nx, ny) = (301, 40);
        let mut grid = MacGrid::new(nx, ny, 0.1);
        let mut seed = 11u32;
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                grid.cell_type[i + j * nx] = match seed >> 30 {
                    0 => CellType::Air,
                    1 => CellType::Solid,
                    _ => CellType::Fluid,
                };
            }
        }
        let old = grid.cell_type.clone();
        let mut want = old.clone();
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let c = i + j * nx;
                let around = [old[c - 1], old[c + 1], old[c - nx], old[c + nx]];
                let wet = around.iter().filter(|&&t| t == CellType::Fluid).count();
                if old[c] == CellType::Air && wet >= 3 && !around.contains(&CellType::Air) {
                    want[c] = CellType::Fluid;
                }
            }
        }
        fill_enclosed_holes(&mut grid);
        assert_eq!(grid.cell_type, want);
        let filled = (0..old.len()).filter(|&c| old[c] != want[c]).count();
        assert!(filled > 20, "{filled} holes filled");
    }

    #[test]
    fn cells_with_particles_are_fluid_and_walls_solid() {
        let mut grid = MacGrid::new(10, 10, 0.1);
        let positions = vec![Vec2::new(0.25, 0.25), Vec2::new(0.55, 0.35)];
        classify_cells(&mut grid, &positions);
        assert_eq!(grid.cell_type[grid.index(2, 2)], CellType::Fluid);
        assert_eq!(grid.cell_type[grid.index(5, 3)], CellType::Fluid);
        assert_eq!(grid.cell_type[grid.index(0, 3)], CellType::Solid);
        assert_eq!(grid.fluid_cells.len(), 2);
    }

    #[test]
    fn apic_keeps_a_rigid_rotation_that_pic_smears() {
        let mut grid = MacGrid::new(24, 24, 0.05);
        let positions = block(&grid, 0.025);
        let centre = Vec2::splat(0.6);
        let omega = 2.0;
        let rigid = |p: Vec2| omega * (p - centre).perp();
        let energy = |v: &[Vec2]| v.iter().map(|v| v.length_squared()).sum::<f32>();
        let start: Vec<Vec2> = positions.iter().map(|&p| rigid(p)).collect();
        let mut results = Vec::new();
        for transfer in [Transfer::Flip, Transfer::Apic] {
            let mut velocities = start.clone();
            let mut affine: Vec<Mat2> = positions
                .iter()
                .map(|_| Mat2::from_cols(Vec2::new(0.0, omega), Vec2::new(-omega, 0.0)))
                .collect();
            for _ in 0..20 {
                splat(&mut grid, &positions, &velocities, &affine, transfer);
                grid_to_particles(
                    &grid,
                    &mut SplatBuffers::default(),
                    &positions,
                    &mut velocities,
                    &mut affine,
                    transfer,
                    0.0,
                    &Serial,
                );
            }
            results.push(energy(&velocities) / energy(&start));
        }
        let (pic, apic) = (results[0], results[1]);
        assert!(
            apic > pic + 0.05,
            "APIC kept {apic:.3} of the energy, PIC {pic:.3}"
        );
    }

    /// `velocities` (with zero matrices) after one grid → particles on `exec`, FLIP ratio 0.9.
    fn gather(
        grid: &MacGrid,
        buffers: &mut SplatBuffers,
        positions: &[Vec2],
        velocities: &[Vec2],
        transfer: Transfer,
        exec: &impl Executor,
    ) -> (Vec<Vec2>, Vec<Mat2>) {
        let (mut v, mut a) = (velocities.to_vec(), vec![Mat2::ZERO; velocities.len()]);
        grid_to_particles(
            grid, buffers, positions, &mut v, &mut a, transfer, 0.9, exec,
        );
        (v, a)
    }

    #[test]
    fn grid_to_particles_is_the_same_on_any_executor() {
        // A block of water with air above it and a few splash particles in the air, so the
        // packed faces mix known and unknown ones; a changed flow gives FLIP a nonzero delta.
        let mut grid = MacGrid::new(40, 30, 0.05);
        let mut positions: Vec<Vec2> = block(&grid, 0.025)
            .into_iter()
            .filter(|p| p.y < 0.7)
            .collect();
        positions.extend((0..20).map(|k| Vec2::new(0.2 + 0.08 * k as f32, 1.2)));
        let velocities: Vec<Vec2> = positions
            .iter()
            .map(|p| Vec2::new((7.0 * p.y).sin(), (5.0 * p.x).cos()))
            .collect();
        let affine = vec![Mat2::ZERO; positions.len()];
        for transfer in [Transfer::Flip, Transfer::Apic] {
            splat(&mut grid, &positions, &velocities, &affine, transfer);
            for (k, u) in grid.u.iter_mut().enumerate() {
                *u += 0.01 * (k % 13) as f32;
            }
            let fresh = &mut SplatBuffers::default();
            let serial = gather(&grid, fresh, &positions, &velocities, transfer, &Serial);
            let fresh = &mut SplatBuffers::default();
            let threaded = gather(
                &grid,
                fresh,
                &positions,
                &velocities,
                transfer,
                &ScopedThreads,
            );
            assert_eq!(serial, threaded, "{transfer:?}");
            assert_ne!(serial.0, velocities, "{transfer:?}: nothing was gathered");
            // Packed again into buffers of the wrong length, the records are the same.
            let mut reused = SplatBuffers::default();
            reused.u_faces.resize(7, [9.0; 3]);
            let again = gather(
                &grid,
                &mut reused,
                &positions,
                &velocities,
                transfer,
                &ScopedThreads,
            );
            assert_eq!(again, serial, "{transfer:?}: reused buffers");
        }
    }

    #[test]
    fn the_splat_on_a_team_sets_the_same_faces_cell_types_and_fluid_list_as_on_one_thread() {
        // 200 × 120 cells, enough to be cut into bands of rows on a team: a moving obstacle in
        // a block of water with two empty one-cell holes (filled as enclosed), and splashes.
        let mut grid = MacGrid::new(200, 120, 0.01);
        let centre = Vec2::new(0.9, 0.4);
        grid.mark_solid_circle(centre, 0.12, Vec2::new(1.5, -0.5));
        // Holes in a band's body and in a band's first row (the bands start every 15 rows).
        let holes = [grid.index(150, 20), grid.index(60, 30)];
        let mut positions: Vec<Vec2> = block(&grid, 0.005)
            .into_iter()
            .filter(|p| p.y < 0.7 && p.distance(centre) > 0.13)
            .filter(|&p| {
                let (i, j) = grid.cell_of(p);
                !holes.contains(&grid.index(i, j))
            })
            .collect();
        positions.extend((0..30).map(|k| Vec2::new(0.1 + 0.06 * k as f32, 1.05)));
        let velocities: Vec<Vec2> = positions
            .iter()
            .map(|p| Vec2::new((9.0 * p.y).sin(), (4.0 * p.x).cos()))
            .collect();
        let affine = vec![Mat2::ZERO; positions.len()];
        let team = crate::sim::team::Team::new(3);
        assert_eq!(
            grid.row_bands(&team).len(),
            CHUNKS + 1,
            "the team cuts the grid"
        );
        // Each run starts from buffers and a grid left by other water (stale band lists).
        let other: Vec<Vec2> = positions
            .iter()
            .map(|&p| p * 0.5 + Vec2::splat(0.05))
            .collect();
        let fresh = || {
            let (mut g, mut b) = (grid.clone(), SplatBuffers::default());
            particles_to_grid(
                &mut g,
                &mut b,
                &other,
                &velocities,
                &affine,
                Transfer::Flip,
                &Serial,
            );
            (g, b)
        };
        let (mut serial, mut buffers) = fresh();
        particles_to_grid(
            &mut serial,
            &mut buffers,
            &positions,
            &velocities,
            &affine,
            Transfer::Flip,
            &Serial,
        );
        let (mut banded, mut buffers) = fresh();
        particles_to_grid(
            &mut banded,
            &mut buffers,
            &positions,
            &velocities,
            &affine,
            Transfer::Flip,
            &team,
        );
        assert_eq!(banded.u, serial.u);
        assert_eq!(banded.v, serial.v);
        assert_eq!(
            (&banded.u_prev, &banded.v_prev),
            (&serial.u_prev, &serial.v_prev)
        );
        assert_eq!(banded.cell_type, serial.cell_type);
        assert_eq!(banded.fluid_cells, serial.fluid_cells);
        // Not trivially so: the obstacle's faces carry its velocity, the hole was filled, and
        // the list holds the fluid cells in order, splashes included.
        let inside = grid.index(90, 40);
        assert_eq!((serial.u[inside], serial.v[inside]), (1.5, -0.5));
        assert_eq!(grid.row_bands(&team)[2], 30);
        for hole in holes {
            assert_eq!(serial.cell_type[hole], CellType::Fluid);
        }
        let fluid: Vec<u32> = (0..serial.len() as u32)
            .filter(|&c| serial.cell_type[c as usize] == CellType::Fluid)
            .collect();
        assert_eq!(serial.fluid_cells, fluid);
        assert!(
            fluid.iter().any(|&c| c as usize / grid.nx > 100),
            "splash cells listed"
        );
    }
}
