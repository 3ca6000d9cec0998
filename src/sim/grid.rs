//! The staggered (MAC) velocity grid and its cell classification.
//!
//! Harlow & Welch's marker-and-cell layout, as used by Bridson (*Fluid Simulation for Computer
//! Graphics*, ch. 2) and Müller's Ten Minute Physics #18: cell `(i, j)` covers
//! `[i·h, (i+1)·h] × [j·h, (j+1)·h]`; `u[i, j]` sits on its left face at `(i·h, (j+½)·h)` and
//! `v[i, j]` on its bottom face at `((i+½)·h, j·h)`. Every array has one entry per cell, indexed
//! `i + j·nx`, so a cell and its left/bottom faces share an index.
//!
//! The outermost ring of cells is solid: it is the tank. The fluid lives in
//! `[h, (nx−1)·h] × [h, (ny−1)·h]`, so every stencil in the interior has all four neighbours
//! without bounds checks.

use crate::sim::parallel::{CHUNKS, Executor, Job, Serial, split_at_bounds, split_from};
use glam::Vec2;

/// Cells from which a whole-grid pass ([`MacGrid::enforce_solid_velocities_on`], the splat's
/// cell classification) runs in bands of rows on a fine-grained executor: at res 200 (72,000
/// cells) each such pass takes 50–100 µs on one core, twice or more a sub-step.
const FINE_GRAINED_CELLS: usize = 16_384;

/// The same on a task pool, whose batches start slower.
const PARALLEL_CELLS: usize = 262_144;

/// What a cell holds this step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum CellType {
    /// Contains at least one particle: pressure is solved here.
    Fluid,
    /// Empty: pressure is zero (the free surface).
    #[default]
    Air,
    /// Tank wall or obstacle: faces touching it carry the solid's velocity.
    Solid,
}

/// The staggered grid: face velocities, cell types, particle density and pressure.
#[derive(Clone, Debug)]
pub struct MacGrid {
    /// Cells across, including the solid border.
    pub nx: usize,
    /// Cells up, including the solid border.
    pub ny: usize,
    /// Cell size in metres.
    pub cell_size: f32,
    /// `1 / cell_size`.
    pub inv_cell_size: f32,
    /// Horizontal velocity on the left face of each cell, m/s.
    pub u: Vec<f32>,
    /// Vertical velocity on the bottom face of each cell, m/s.
    pub v: Vec<f32>,
    /// `u` as it was after the particle-to-grid transfer, before projection (FLIP needs the change).
    pub u_prev: Vec<f32>,
    /// `v` as it was after the particle-to-grid transfer, before projection.
    pub v_prev: Vec<f32>,
    /// Transfer weights accumulated on `u` faces (scratch).
    pub u_weight: Vec<f32>,
    /// Transfer weights accumulated on `v` faces (scratch).
    pub v_weight: Vec<f32>,
    /// Cell classification.
    pub cell_type: Vec<CellType>,
    /// Whether a cell is a tank wall or obstacle, independent of this step's particles.
    pub solid: Vec<bool>,
    /// Velocity of the solid occupying a cell (zero for tank walls), m/s.
    pub solid_velocity: Vec<Vec2>,
    /// Particles per cell, splatted bilinearly onto cell centres.
    pub density: Vec<f32>,
    /// Density of undisturbed water in particles per cell, from the packing; `0` until known.
    pub rest_density: f32,
    /// Kinematic pressure scaled by `dt / (ρ·h)` (the projection's unknown), warm start for PCG.
    pub pressure: Vec<f32>,
    /// Indices of this step's fluid cells in row-major order: the projection works only on these.
    pub fluid_cells: Vec<u32>,
    /// Fractional solid faces ([`super::cut_faces`]): empty while obstacles are voxelised.
    pub cut: CutFaces,
}

/// The faces that obstacles cut, for [`FluidParams::cut_solid_faces`](super::FluidParams):
/// Batty, Bertails & Bridson's fractional face weights ([`super::cut_faces`]).
///
/// Every vector is empty while the obstacles are voxelised; when they are cut, each has one
/// entry per cell, like the grid's. Faces that touch a solid cell keep `open = 1` and the
/// solid's velocity on the face itself ([`MacGrid::enforce_solid_velocities`]): only a face
/// between two non-solid cells is ever partly open.
#[derive(Clone, Debug, Default)]
pub struct CutFaces {
    /// Share of each `u` face (its length) outside every obstacle, in `[0, 1]`.
    pub open_u: Vec<f32>,
    /// Share of each `v` face outside every obstacle, in `[0, 1]`.
    pub open_v: Vec<f32>,
    /// `x` velocity of the obstacle covering the rest of each `u` face (zero where none does).
    pub solid_u: Vec<f32>,
    /// `y` velocity of the obstacle covering the rest of each `v` face.
    pub solid_v: Vec<f32>,
    /// The obstacles' rim cells, in index order: those not covered whole whose centre lies
    /// inside an obstacle or within a cell of it. The splat seldom puts a particle centre
    /// there, so they take the type of the water around them
    /// ([`super::cut_faces::wet_cut_cells`]).
    pub cells: Vec<u32>,
    /// The cells `[i0, j0, i1, j1)` of each obstacle's box: every face that is not whole is the
    /// left or lower face of a cell in one of them, so passes that treat cut faces visit only
    /// these.
    pub boxes: Vec<[usize; 4]>,
}

/// Every cell of the boxes `[i0, j0, i1, j1)` on a grid `nx` cells across, row by row.
pub fn cells_in_boxes(boxes: &[[usize; 4]], nx: usize) -> impl Iterator<Item = usize> + '_ {
    boxes.iter().flat_map(move |&[i0, j0, i1, j1]| {
        (j0..j1).flat_map(move |j| (i0..i1).map(move |i| i + j * nx))
    })
}

impl CutFaces {
    /// Whether any face is cut this sub-step (the vectors are filled).
    #[inline]
    pub fn active(&self) -> bool {
        !self.open_u.is_empty()
    }

    /// Every cell of the boxes, row by row (a cell in two boxes comes twice).
    pub fn box_cells(&self, nx: usize) -> impl Iterator<Item = usize> + '_ {
        cells_in_boxes(&self.boxes, nx)
    }

    /// Outflow of cell `c` of a grid `nx` cells across with face velocities `u` and `v`, in
    /// face-velocity units: through each face its open share at the face's velocity plus the
    /// rest at the obstacle's.
    #[inline]
    pub fn divergence(&self, u: &[f32], v: &[f32], nx: usize, c: usize) -> f32 {
        let flux_u = |f: usize| self.open_u[f] * u[f] + (1.0 - self.open_u[f]) * self.solid_u[f];
        let flux_v = |f: usize| self.open_v[f] * v[f] + (1.0 - self.open_v[f]) * self.solid_v[f];
        flux_u(c + 1) - flux_u(c) + flux_v(c + nx) - flux_v(c)
    }
}

impl MacGrid {
    /// An empty grid of `nx × ny` cells of size `cell_size`, with its border ring solid.
    ///
    /// # Panics
    /// If `nx` or `ny` is below 3 or `cell_size` is not positive: scenes validate first.
    pub fn new(nx: usize, ny: usize, cell_size: f32) -> Self {
        assert!(
            nx >= 3 && ny >= 3 && cell_size > 0.0,
            "grid must be at least 3×3 cells of positive size"
        );
        let n = nx * ny;
        let mut grid = Self {
            nx,
            ny,
            cell_size,
            inv_cell_size: 1.0 / cell_size,
            u: vec![0.0; n],
            v: vec![0.0; n],
            u_prev: vec![0.0; n],
            v_prev: vec![0.0; n],
            u_weight: vec![0.0; n],
            v_weight: vec![0.0; n],
            cell_type: vec![CellType::Air; n],
            solid: vec![false; n],
            solid_velocity: vec![Vec2::ZERO; n],
            density: vec![0.0; n],
            rest_density: 0.0,
            pressure: vec![0.0; n],
            fluid_cells: Vec::with_capacity(n),
            cut: CutFaces::default(),
        };
        grid.reset_solids();
        grid
    }

    /// Number of cells.
    #[inline]
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    /// Always false: a grid has at least 3×3 cells.
    #[inline]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Index of cell `(i, j)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize) -> usize {
        i + j * self.nx
    }

    /// Lower-left corner of the fluid region (inner face of the tank walls), m.
    #[inline]
    pub fn interior_min(&self) -> Vec2 {
        Vec2::splat(self.cell_size)
    }

    /// Upper-right corner of the fluid region, m.
    #[inline]
    pub fn interior_max(&self) -> Vec2 {
        Vec2::new((self.nx - 1) as f32, (self.ny - 1) as f32) * self.cell_size
    }

    /// Interior size (tank width and height), m.
    #[inline]
    pub fn interior_size(&self) -> Vec2 {
        self.interior_max() - self.interior_min()
    }

    /// The cell containing world point `p`, clamped into the grid.
    #[inline]
    pub fn cell_of(&self, p: Vec2) -> (usize, usize) {
        let i = ((p.x * self.inv_cell_size) as isize).clamp(0, self.nx as isize - 1) as usize;
        let j = ((p.y * self.inv_cell_size) as isize).clamp(0, self.ny as isize - 1) as usize;
        (i, j)
    }

    /// Marks only the tank walls solid, at rest.
    pub fn reset_solids(&mut self) {
        let (nx, ny) = (self.nx, self.ny);
        // Row by row as fills, which run as wide stores: this runs every sub-step over the whole
        // grid (cell by cell, about 0.1 ms at res 200).
        self.solid_velocity.fill(Vec2::ZERO);
        for (j, row) in self.solid.chunks_exact_mut(nx).enumerate() {
            row.fill(j == 0 || j == ny - 1);
            row[0] = true;
            row[nx - 1] = true;
        }
    }

    /// Marks every interior cell whose centre lies inside the circle solid, moving with `velocity`.
    pub fn mark_solid_circle(&mut self, center: Vec2, radius: f32, velocity: Vec2) {
        let h = self.cell_size;
        let lo = ((center - Vec2::splat(radius)) * self.inv_cell_size)
            .floor()
            .max(Vec2::ONE);
        let hi = ((center + Vec2::splat(radius)) * self.inv_cell_size)
            .ceil()
            .min(Vec2::new((self.nx - 2) as f32, (self.ny - 2) as f32));
        if lo.x > hi.x || lo.y > hi.y {
            return;
        }
        let r2 = radius * radius;
        for j in lo.y as usize..=hi.y as usize {
            for i in lo.x as usize..=hi.x as usize {
                let centre = Vec2::new((i as f32 + 0.5) * h, (j as f32 + 0.5) * h);
                if centre.distance_squared(center) < r2 {
                    let c = self.index(i, j);
                    self.solid[c] = true;
                    self.solid_velocity[c] = velocity;
                }
            }
        }
    }

    /// Sets every face that touches a solid cell to that solid's velocity (the no-penetration
    /// condition), so a moving obstacle pushes the water in the projection.
    pub fn enforce_solid_velocities(&mut self) {
        self.enforce_solid_velocities_on(&Serial);
    }

    /// [`Self::enforce_solid_velocities`] in bands of rows on `exec` (each face is set from
    /// the solid flags alone, so the result is the same on any executor).
    pub fn enforce_solid_velocities_on(&mut self, exec: &impl Executor) {
        let nx = self.nx;
        let rows = self.row_bands(exec);
        let cuts: Vec<usize> = rows.iter().map(|&r| r * nx).collect();
        let (solid, velocity) = (&self.solid[..], &self.solid_velocity[..]);
        let jobs: Vec<Job> = split_at_bounds(&mut self.u, &cuts)
            .into_iter()
            .zip(split_at_bounds(&mut self.v, &cuts))
            .zip(&rows)
            .map(|((u, v), &j0)| {
                Box::new(move || solid_faces(solid, velocity, nx, u, v, j0)) as Job
            })
            .collect();
        exec.run(jobs);
    }

    /// Row cuts `[0, …, ny]` for a whole-grid pass on `exec`: [`CHUNKS`] bands where the grid
    /// is big enough to pay for the hand-off (`FINE_GRAINED_CELLS`), else one.
    pub fn row_bands(&self, exec: &impl Executor) -> Vec<usize> {
        let bands = if self.len() >= split_from(exec, PARALLEL_CELLS, FINE_GRAINED_CELLS) {
            CHUNKS.min(self.ny)
        } else {
            1
        };
        (0..=bands).map(|k| k * self.ny / bands).collect()
    }

    /// Velocity divergence of cell `c` in face-velocity units (m/s): `Σ outflow`. Divide by the
    /// cell size for 1/s. Where obstacles cut faces, each face's flux is its open share at the
    /// face's velocity plus the rest at the obstacle's ([`CutFaces`]).
    #[inline]
    pub fn divergence(&self, c: usize) -> f32 {
        if self.cut.active() {
            return self.cut.divergence(&self.u, &self.v, self.nx, c);
        }
        self.whole_face_divergence(c)
    }

    /// [`Self::divergence`] of a cell whose four faces are whole: the same bits as the cut
    /// divergence there (open shares of 1 and obstacle velocities of 0 change no sum).
    #[inline]
    pub fn whole_face_divergence(&self, c: usize) -> f32 {
        self.u[c + 1] - self.u[c] + self.v[c + self.nx] - self.v[c]
    }

    /// The four grid nodes around `p` on a lattice shifted by `offset` cells, with their bilinear
    /// weights, ordered `(i, j), (i+1, j), (i, j+1), (i+1, j+1)`.
    #[inline]
    pub fn stencil(&self, p: Vec2, offset: Vec2) -> ([usize; 4], [f32; 4]) {
        let (idx, w, _) = self.stencil_with_gradient(p, offset);
        (idx, w)
    }

    /// [`Self::stencil`] plus each weight's gradient with respect to `p` (for APIC).
    #[inline]
    pub fn stencil_with_gradient(
        &self,
        p: Vec2,
        offset: Vec2,
    ) -> ([usize; 4], [f32; 4], [Vec2; 4]) {
        let f = p * self.inv_cell_size - offset;
        let max = Vec2::new((self.nx - 2) as f32, (self.ny - 2) as f32);
        // Truncation is `floor` for the non-negative coordinates inside the grid, and unlike
        // `f32::floor` it needs no libm call on baseline x86-64 (no SSE4.1 rounding).
        let base = Vec2::new(f.x.max(0.0) as i32 as f32, f.y.max(0.0) as i32 as f32).min(max);
        let t = (f - base).clamp(Vec2::ZERO, Vec2::ONE);
        let c = base.x as usize + base.y as usize * self.nx;
        let (sx, sy) = (1.0 - t.x, 1.0 - t.y);
        let g = self.inv_cell_size;
        (
            [c, c + 1, c + self.nx, c + self.nx + 1],
            [sx * sy, t.x * sy, sx * t.y, t.x * t.y],
            [
                Vec2::new(-sy, -sx) * g,
                Vec2::new(sy, -t.x) * g,
                Vec2::new(-t.y, sx) * g,
                Vec2::new(t.y, t.x) * g,
            ],
        )
    }
}

/// The faces of whole rows `j0..` held in `u` and `v` that touch a solid cell, set to its
/// velocity: a `u` face to the solid cell's on its right, else its left; a `v` face to the one
/// above it, else below. The grid's left column of `u` and bottom row of `v` face nothing.
fn solid_faces(
    solid: &[bool],
    velocity: &[Vec2],
    nx: usize,
    u: &mut [f32],
    v: &mut [f32],
    j0: usize,
) {
    for (r, (u, v)) in u
        .chunks_exact_mut(nx)
        .zip(v.chunks_exact_mut(nx))
        .enumerate()
    {
        let row = (j0 + r) * nx;
        let (s, sv) = (&solid[row..row + nx], &velocity[row..row + nx]);
        for i in 1..nx {
            if s[i] || s[i - 1] {
                u[i] = if s[i] { sv[i].x } else { sv[i - 1].x };
            }
        }
        if row > 0 {
            let (b, bv) = (&solid[row - nx..row], &velocity[row - nx..row]);
            for i in 0..nx {
                if s[i] || b[i] {
                    v[i] = if s[i] { sv[i].y } else { bv[i].y };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stencil_weights_sum_to_one_and_reproduce_linear_fields() {
        let grid = MacGrid::new(12, 9, 0.1);
        for k in 0..50 {
            let p = Vec2::new(0.1 + 0.017 * k as f32, 0.1 + 0.013 * k as f32);
            for offset in [Vec2::new(0.0, 0.5), Vec2::new(0.5, 0.0), Vec2::splat(0.5)] {
                let (idx, w, grad) = grid.stencil_with_gradient(p, offset);
                assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-6);
                assert!(grad.iter().sum::<Vec2>().length() < 1e-4);
                // A linear field f(x) = 2x + 3y is interpolated exactly and its gradient recovered.
                let node = |c: usize| {
                    let (i, j) = (c % grid.nx, c / grid.nx);
                    (Vec2::new(i as f32, j as f32) + offset) * grid.cell_size
                };
                let f = |q: Vec2| 2.0 * q.x + 3.0 * q.y;
                let value: f32 = idx.iter().zip(w).map(|(&c, w)| w * f(node(c))).sum();
                let gradient: Vec2 = idx.iter().zip(grad).map(|(&c, g)| g * f(node(c))).sum();
                assert!((value - f(p)).abs() < 1e-4, "value {value} vs {}", f(p));
                assert!(
                    (gradient - Vec2::new(2.0, 3.0)).length() < 1e-2,
                    "gradient {gradient}"
                );
            }
        }
    }

    #[test]
    fn border_ring_is_solid_and_interior_is_not() {
        let grid = MacGrid::new(6, 5, 0.5);
        let solid: usize = grid.solid.iter().filter(|&&s| s).count();
        assert_eq!(solid, 2 * 6 + 2 * 5 - 4);
        assert!(!grid.solid[grid.index(1, 1)]);
        assert_eq!(grid.interior_size(), Vec2::new(2.0, 1.5));
    }

    #[test]
    fn solid_faces_set_in_bands_on_a_team_are_those_set_on_one_thread() {
        let mut grid = MacGrid::new(180, 120, 0.01);
        grid.mark_solid_circle(Vec2::new(0.6, 0.5), 0.2, Vec2::new(-2.0, 0.7));
        grid.mark_solid_circle(Vec2::new(1.2, 0.3), 0.1, Vec2::new(0.4, 3.0));
        for c in 0..grid.len() {
            grid.u[c] = (c % 17) as f32;
            grid.v[c] = (c % 23) as f32;
        }
        let team = crate::sim::team::Team::new(3);
        assert!(grid.row_bands(&team).len() > 2, "the team cuts the grid");
        let (mut serial, mut banded) = (grid.clone(), grid.clone());
        serial.enforce_solid_velocities();
        banded.enforce_solid_velocities_on(&team);
        assert_eq!((&banded.u, &banded.v), (&serial.u, &serial.v));
        // Walls at rest, obstacles moving, the faces between two fluid cells untouched; a face
        // between the obstacle and fluid takes the obstacle's velocity from either side.
        assert_eq!(serial.u[serial.index(0, 50) + 1], 0.0);
        assert_eq!(serial.v[serial.index(60, 50)], 0.7);
        assert_eq!(serial.u[serial.index(120, 30)], 0.4);
        let free = serial.index(150, 100);
        assert_eq!(
            (serial.u[free], serial.v[free]),
            (grid.u[free], grid.v[free])
        );
        let edge = (1..serial.nx)
            .map(|i| serial.index(i, 50))
            .find(|&c| serial.solid[c - 1] && !serial.solid[c] && c % serial.nx > 30)
            .unwrap();
        assert_eq!(serial.u[edge], -2.0);
    }

    #[test]
    fn moving_obstacle_faces_carry_its_velocity() {
        let mut grid = MacGrid::new(20, 20, 0.1);
        grid.mark_solid_circle(Vec2::new(1.0, 1.0), 0.25, Vec2::new(3.0, -1.0));
        grid.enforce_solid_velocities();
        let c = grid.index(10, 10);
        assert!(grid.solid[c]);
        assert_eq!(grid.u[c], 3.0);
        assert_eq!(grid.v[c], -1.0);
        assert_eq!(grid.u[grid.index(2, 10)], 0.0);
    }
}
