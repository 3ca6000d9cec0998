//! The particle hash: a uniform grid whose cells list the particles inside them, and the sort
//! that reorders the particles into its cell order.
//!
//! Separation ([`super::separation`]) finds its neighbours here, as Müller's Ten Minute Physics
//! #18 does: cells of 2.2·r, filled by a counting sort. Every sub-step that separates, and the
//! first of each step, the particles are also *reordered* into hash-cell order
//! ([`sort_particles`]): neighbours then sit next to each other in memory, each band of hash rows
//! is one contiguous range of particles (which lets separation run bands in parallel), and every
//! later stage reads the grid in row order.
//!
//! The sort runs on one thread. Cut into parts on the pool (per-part histograms over the cells
//! each part touched, offsets by ranges of cells, a scattered placement, the permutation in
//! ranges of the output), it was no faster on two cores: its passes are bound by memory
//! traffic there (README, "tried and dropped").

use glam::{Mat2, Vec2};

/// A uniform grid over the tank whose cells list the particles inside them (counting sort).
#[derive(Clone, Debug, Default)]
pub struct ParticleHash {
    spacing: f32,
    inv_spacing: f32,
    pub(super) nx: usize,
    pub(super) ny: usize,
    /// `cell_start[c]..cell_start[c + 1]` indexes `sorted` for the particles of cell `c`.
    pub(super) cell_start: Vec<u32>,
    /// Particle indices, grouped by cell.
    pub(super) sorted: Vec<u32>,
    /// The hash cell of each particle when the hash was built.
    pub(super) cell_of: Vec<u32>,
    /// Whether the particles have been reordered so that `sorted` is the identity.
    pub(super) ordered: bool,
    scratch_vec: Vec<Vec2>,
    scratch_mat: Vec<Mat2>,
    scratch_cell: Vec<u32>,
}

impl ParticleHash {
    /// A hash over `[0, size]` with cells of `spacing` metres.
    pub fn new(size: Vec2, spacing: f32) -> Self {
        let nx = (size.x / spacing).floor() as usize + 1;
        let ny = (size.y / spacing).floor() as usize + 1;
        Self {
            spacing,
            inv_spacing: 1.0 / spacing,
            nx,
            ny,
            cell_start: vec![0; nx * ny + 1],
            ..Default::default()
        }
    }

    /// Cell size in metres.
    pub fn spacing(&self) -> f32 {
        self.spacing
    }

    #[inline]
    pub(super) fn cell_coords(&self, p: Vec2) -> (usize, usize) {
        let i = ((p.x * self.inv_spacing) as isize).clamp(0, self.nx as isize - 1) as usize;
        let j = ((p.y * self.inv_spacing) as isize).clamp(0, self.ny as isize - 1) as usize;
        (i, j)
    }

    /// Sorts the particle indices into cells by counting sort: O(n + cells), no allocation once
    /// the buffers have grown to the particle count.
    pub fn build(&mut self, positions: &[Vec2]) {
        let n = positions.len();
        self.ordered = false;
        self.cell_start.fill(0);
        self.cell_of.resize(n, 0);
        self.sorted.resize(n, 0);
        for (k, &p) in positions.iter().enumerate() {
            let (i, j) = self.cell_coords(p);
            let c = i + j * self.nx;
            self.cell_of[k] = c as u32;
            self.cell_start[c] += 1;
        }
        let mut running = 0u32;
        for start in self.cell_start.iter_mut() {
            running += *start;
            *start = running;
        }
        // `cell_start[c]` now holds the end of cell `c`; filling backwards turns it into the start.
        for k in (0..n).rev() {
            let c = self.cell_of[k] as usize;
            self.cell_start[c] -= 1;
            self.sorted[self.cell_start[c] as usize] = k as u32;
        }
    }

    /// Particle indices grouped by hash cell, in cell order.
    pub fn sorted_indices(&self) -> &[u32] {
        &self.sorted
    }

    /// Calls `f(j)` for every particle `j` in the 3×3 hash cells around cell `cell`.
    #[inline]
    pub(super) fn for_each_near_cell(&self, cell: usize, mut f: impl FnMut(usize)) {
        let (ci, cj) = (cell % self.nx, cell / self.nx);
        for j in cj.saturating_sub(1)..(cj + 2).min(self.ny) {
            let row = j * self.nx;
            let lo = self.cell_start[row + ci.saturating_sub(1)] as usize;
            let hi = self.cell_start[row + (ci + 2).min(self.nx)] as usize;
            for &k in &self.sorted[lo..hi] {
                f(k as usize);
            }
        }
    }

    /// Calls `f(j)` for every particle `j` in the 3×3 hash cells around `p`.
    #[inline]
    pub fn for_each_near(&self, p: Vec2, f: impl FnMut(usize)) {
        let (i, j) = self.cell_coords(p);
        self.for_each_near_cell(i + j * self.nx, f);
    }

    /// First particle (in sorted order) of hash row `row`; `row == ny` gives the count.
    #[inline]
    pub(super) fn row_start(&self, row: usize) -> usize {
        self.cell_start[(row * self.nx).min(self.nx * self.ny)] as usize
    }
}

/// Builds the hash and reorders the particles into hash-cell order, so that neighbours are
/// neighbours in memory. Afterwards the hash indexes the reordered particles directly. `extra`
/// (the kept start positions, when there are any) is permuted alongside if it has one entry per
/// particle.
pub fn sort_particles(
    hash: &mut ParticleHash,
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
    extra: &mut [Vec2],
) {
    hash.build(positions);
    let n = positions.len();
    let ParticleHash {
        sorted,
        cell_of,
        scratch_vec,
        scratch_mat,
        scratch_cell,
        ..
    } = hash;
    scratch_vec.clear();
    scratch_vec.extend(sorted.iter().map(|&k| positions[k as usize]));
    positions.copy_from_slice(scratch_vec);
    scratch_vec.clear();
    scratch_vec.extend(sorted.iter().map(|&k| velocities[k as usize]));
    velocities.copy_from_slice(scratch_vec);
    if extra.len() == n {
        scratch_vec.clear();
        scratch_vec.extend(sorted.iter().map(|&k| extra[k as usize]));
        extra.copy_from_slice(scratch_vec);
    }
    if affine.len() == n {
        scratch_mat.clear();
        scratch_mat.extend(sorted.iter().map(|&k| affine[k as usize]));
        affine.copy_from_slice(scratch_mat);
    }
    scratch_cell.clear();
    scratch_cell.extend(sorted.iter().map(|&k| cell_of[k as usize]));
    std::mem::swap(cell_of, scratch_cell);
    for (k, s) in sorted.iter_mut().enumerate() {
        *s = k as u32;
    }
    hash.ordered = true;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scattered(n: usize) -> Vec<Vec2> {
        (0..n)
            .map(|k| Vec2::new((k * 37 % 101) as f32 * 0.01, (k * 53 % 97) as f32 * 0.01))
            .collect()
    }

    #[test]
    fn counting_sort_groups_every_particle_once() {
        let positions = scattered(500);
        let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.05);
        hash.build(&positions);
        let mut seen = hash.sorted_indices().to_vec();
        seen.sort_unstable();
        assert_eq!(seen, (0..500).collect::<Vec<u32>>());
        // Every particle within one spacing of a query point is visited.
        let q = Vec2::new(0.5, 0.5);
        let mut near = Vec::new();
        hash.for_each_near(q, |k| near.push(k));
        for (k, p) in positions.iter().enumerate() {
            if p.distance(q) < 0.05 {
                assert!(near.contains(&k), "particle {k} at {p} missed");
            }
        }
    }

    #[test]
    fn sorting_permutes_particles_into_cell_order_and_keeps_pairs_together() {
        let mut p = scattered(400);
        let mut v: Vec<Vec2> = p.iter().map(|p| *p * 2.0).collect();
        let mut a = vec![Mat2::IDENTITY; 400];
        let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.05);
        sort_particles(&mut hash, &mut p, &mut v, &mut a, &mut []);
        assert!(
            p.iter().zip(&v).all(|(p, v)| *v == *p * 2.0),
            "velocities no longer match positions"
        );
        let cells: Vec<(usize, usize)> = p
            .iter()
            .map(|&q| hash.cell_coords(q))
            .map(|(i, j)| (j, i))
            .collect();
        assert!(
            cells.windows(2).all(|w| w[0] <= w[1]),
            "not in row-major cell order"
        );
    }
}
