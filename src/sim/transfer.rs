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

use super::{CellType, MacGrid, Transfer};
use glam::{Mat2, Vec2};

const U_OFFSET: Vec2 = Vec2::new(0.0, 0.5);
const V_OFFSET: Vec2 = Vec2::new(0.5, 0.0);

/// Splats particle velocities onto the grid faces, remembers the result for FLIP, enforces the
/// solid boundary velocities, and classifies cells as fluid, air or solid.
///
/// `affine` is read only for [`Transfer::Apic`]; its columns are the gradients of the particle's
/// `u` and `v` velocity components (`x_axis = ∇u`, `y_axis = ∇v`).
pub fn particles_to_grid(
    grid: &mut MacGrid,
    positions: &[Vec2],
    velocities: &[Vec2],
    affine: &[Mat2],
    transfer: Transfer,
) {
    grid.u.fill(0.0);
    grid.v.fill(0.0);
    grid.u_weight.fill(0.0);
    grid.v_weight.fill(0.0);
    let nx = grid.nx;
    let h = grid.cell_size;
    let apic = transfer == Transfer::Apic && affine.len() == positions.len();
    for (k, (&p, &vel)) in positions.iter().zip(velocities).enumerate() {
        let (idx, w) = grid.stencil(p, U_OFFSET);
        for (&c, w) in idx.iter().zip(w) {
            let mut value = vel.x;
            if apic {
                let node = Vec2::new((c % nx) as f32, (c / nx) as f32 + 0.5) * h;
                value += affine[k].x_axis.dot(node - p);
            }
            grid.u[c] += w * value;
            grid.u_weight[c] += w;
        }
        let (idx, w) = grid.stencil(p, V_OFFSET);
        for (&c, w) in idx.iter().zip(w) {
            let mut value = vel.y;
            if apic {
                let node = Vec2::new((c % nx) as f32 + 0.5, (c / nx) as f32) * h;
                value += affine[k].y_axis.dot(node - p);
            }
            grid.v[c] += w * value;
            grid.v_weight[c] += w;
        }
    }
    for (u, &w) in grid.u.iter_mut().zip(&grid.u_weight) {
        if w > 0.0 {
            *u /= w;
        }
    }
    for (v, &w) in grid.v.iter_mut().zip(&grid.v_weight) {
        if w > 0.0 {
            *v /= w;
        }
    }
    // FLIP's reference is the splatted field *before* the walls act, so the change a wall or a
    // moving obstacle imposes on a face reaches the particles like the pressure's does.
    grid.u_prev.copy_from_slice(&grid.u);
    grid.v_prev.copy_from_slice(&grid.v);
    grid.enforce_solid_velocities();
    classify_cells(grid, positions);
}

/// Solid where the grid says solid, fluid where a particle sits, air elsewhere; fills
/// [`MacGrid::fluid_cells`].
pub fn classify_cells(grid: &mut MacGrid, positions: &[Vec2]) {
    for (t, &s) in grid.cell_type.iter_mut().zip(&grid.solid) {
        *t = if s { CellType::Solid } else { CellType::Air };
    }
    for &p in positions {
        let (i, j) = grid.cell_of(p);
        let c = grid.index(i, j);
        if grid.cell_type[c] == CellType::Air {
            grid.cell_type[c] = CellType::Fluid;
        }
    }
    grid.fluid_cells.clear();
    for (c, &t) in grid.cell_type.iter().enumerate() {
        if t == CellType::Fluid {
            grid.fluid_cells.push(c as u32);
        }
    }
}

/// Interpolates one velocity component at `p` over the faces that carry information, returning
/// `(value, change since projection, gradient)`, or `None` if no face around `p` does.
#[inline]
fn gather(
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
            gw += grad[k];
            gv += grad[k] * field[c];
        }
    }
    if ws <= 0.0 {
        return None;
    }
    let value = value / ws;
    // Gradient of the renormalised interpolant Σwᵢuᵢ / Σwᵢ.
    let gradient = (gv - gw * value) / ws;
    Some((value, delta / ws, gradient))
}

/// Moves the projected grid velocities back to the particles.
///
/// With [`Transfer::Flip`], `v ← (1 − α)·v_PIC + α·(v + Δv_grid)` for `α = flip_ratio`. With
/// [`Transfer::Apic`], `v ← v_PIC` and `affine ← ∇v_grid`.
pub fn grid_to_particles(
    grid: &MacGrid,
    positions: &[Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
    transfer: Transfer,
    flip_ratio: f32,
) {
    let nx = grid.nx;
    let apic = transfer == Transfer::Apic && affine.len() == positions.len();
    for (k, (&p, vel)) in positions.iter().zip(velocities.iter_mut()).enumerate() {
        let gu = gather(grid, p, U_OFFSET, 1, &grid.u, &grid.u_prev);
        let gv = gather(grid, p, V_OFFSET, nx, &grid.v, &grid.v_prev);
        if apic {
            let mut c = Mat2::ZERO;
            if let Some((value, _, gradient)) = gu {
                vel.x = value;
                c.x_axis = gradient;
            }
            if let Some((value, _, gradient)) = gv {
                vel.y = value;
                c.y_axis = gradient;
            }
            affine[k] = c;
        } else {
            if let Some((pic, delta, _)) = gu {
                vel.x = (1.0 - flip_ratio) * pic + flip_ratio * (vel.x + delta);
            }
            if let Some((pic, delta, _)) = gv {
                vel.y = (1.0 - flip_ratio) * pic + flip_ratio * (vel.y + delta);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
                particles_to_grid(&mut grid, &positions, &velocities, &affine, transfer);
                // Only interior faces away from walls carry the flow; walls carry zero.
                let c = grid.index(8, 8);
                assert!((grid.u[c] - flow.x).abs() < 1e-5);
                assert!((grid.v[c] - flow.y).abs() < 1e-5);
                grid_to_particles(
                    &grid,
                    &positions,
                    &mut velocities,
                    &mut affine,
                    transfer,
                    flip_ratio,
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
                particles_to_grid(&mut grid, &positions, &velocities, &affine, transfer);
                grid_to_particles(
                    &grid,
                    &positions,
                    &mut velocities,
                    &mut affine,
                    transfer,
                    0.0,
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
}
