//! Particle density per cell, the rest density, and the fluid volume they imply.
//!
//! FLIP has no volume constraint of its own: a divergence-free grid still lets particles drift
//! into clumps, and the fluid slowly loses volume. Müller's Ten Minute Physics #18 measures the
//! particle density on cell centres and lets the pressure solve push compressed cells apart
//! (drift compensation, see [`crate::sim::pressure`]). The rest density comes from the packing the
//! scenes spawn with: hexagonal rows of spacing `2r`, `√3·r` apart, give `h² / (2√3·r²)` particles
//! per cell.

use super::MacGrid;
use glam::Vec2;

/// Particles per cell of undisturbed water packed hexagonally with radius `radius`.
pub fn rest_density(cell_size: f32, radius: f32) -> f32 {
    cell_size * cell_size / (2.0 * 3f32.sqrt() * radius * radius)
}

/// Splats every particle bilinearly onto the cell centres: [`MacGrid::density`] in particles
/// per cell.
pub fn update_density(grid: &mut MacGrid, positions: &[Vec2]) {
    grid.density.fill(0.0);
    for &p in positions {
        let (idx, w) = grid.stencil(p, Vec2::splat(0.5));
        for (&c, w) in idx.iter().zip(w) {
            grid.density[c] += w;
        }
    }
}

/// Fluid area in m² (per metre of depth): each cell counts the fraction of rest density it holds,
/// capped at one, so compressed clumps count as the smaller volume they occupy while thin
/// surface cells and spray keep their share.
pub fn fluid_volume(grid: &MacGrid) -> f32 {
    if grid.rest_density <= 0.0 {
        return 0.0;
    }
    let inv = 1.0 / grid.rest_density;
    // Eight running sums, one per lane, so that the additions vectorise instead of waiting on
    // one another.
    let mut lanes = [0.0f32; 8];
    let mut rows = grid.density.chunks_exact(8);
    for r in &mut rows {
        for (l, &d) in lanes.iter_mut().zip(r) {
            *l += (d * inv).min(1.0);
        }
    }
    for (l, &d) in lanes.iter_mut().zip(rows.remainder()) {
        *l += (d * inv).min(1.0);
    }
    let cells = ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]))
        + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]));
    cells * grid.cell_size * grid.cell_size
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_packing_has_the_rest_density() {
        let h = 0.1;
        let r = 0.3 * h;
        let mut grid = MacGrid::new(40, 40, h);
        let (dx, dy) = (2.0 * r, 3f32.sqrt() * r);
        let mut positions = Vec::new();
        for row in 0..200 {
            for col in 0..200 {
                let x = 1.0 + col as f32 * dx + if row % 2 == 1 { r } else { 0.0 };
                let y = 1.0 + row as f32 * dy;
                if x < 3.0 && y < 3.0 {
                    positions.push(Vec2::new(x, y));
                }
            }
        }
        update_density(&mut grid, &positions);
        let rest = rest_density(h, r);
        let c = grid.index(20, 20);
        assert!(
            (grid.density[c] / rest - 1.0).abs() < 0.05,
            "{} vs {rest}",
            grid.density[c]
        );
        let sum: f32 = grid.density.iter().sum();
        assert!((sum - positions.len() as f32).abs() < 1e-2 * positions.len() as f32);
        grid.rest_density = rest;
        // The block is 2 m × 2 m of water.
        assert!(
            (fluid_volume(&grid) - 4.0).abs() < 0.1,
            "volume {}",
            fluid_volume(&grid)
        );
    }
}
