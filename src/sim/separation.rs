//! Particle separation: pushing overlapping particles apart.
//!
//! FLIP particles drift into clumps and leave gaps, which the grid cannot see below its
//! resolution. Müller's Ten Minute Physics #18 (`pushParticlesApart`) fixes this with a few
//! Gauss–Seidel passes that move every pair closer than one particle diameter apart by half the
//! overlap each. The neighbour search is a uniform hash grid of cell size 2.2·r built by counting
//! sort, so it allocates nothing after the first step and visits particles in cell order.

use glam::Vec2;

/// A uniform grid over the tank whose cells list the particles inside them (counting sort).
#[derive(Clone, Debug, Default)]
pub struct ParticleHash {
    spacing: f32,
    inv_spacing: f32,
    nx: usize,
    ny: usize,
    /// `cell_start[c]..cell_start[c + 1]` indexes `sorted` for the particles of cell `c`.
    cell_start: Vec<u32>,
    /// Particle indices, grouped by cell.
    sorted: Vec<u32>,
    /// The hash cell of each particle (scratch).
    cell_of: Vec<u32>,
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
            sorted: Vec::new(),
            cell_of: Vec::new(),
        }
    }

    /// Cell size in metres.
    pub fn spacing(&self) -> f32 {
        self.spacing
    }

    #[inline]
    fn cell_coords(&self, p: Vec2) -> (usize, usize) {
        let i = ((p.x * self.inv_spacing) as isize).clamp(0, self.nx as isize - 1) as usize;
        let j = ((p.y * self.inv_spacing) as isize).clamp(0, self.ny as isize - 1) as usize;
        (i, j)
    }

    /// Sorts the particle indices into cells by counting sort: O(n + cells), no allocation once
    /// the buffers have grown to the particle count.
    pub fn build(&mut self, positions: &[Vec2]) {
        let n = positions.len();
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

    /// Particle indices grouped by hash cell, in cell order: a cache-friendly particle order.
    pub fn sorted_indices(&self) -> &[u32] {
        &self.sorted
    }

    /// Calls `f(j)` for every particle `j` in the 3×3 hash cells around `p`.
    #[inline]
    pub fn for_each_near(&self, p: Vec2, mut f: impl FnMut(usize)) {
        let (ci, cj) = self.cell_coords(p);
        for j in cj.saturating_sub(1)..(cj + 2).min(self.ny) {
            let row = j * self.nx;
            let lo = self.cell_start[row + ci.saturating_sub(1)] as usize;
            let hi = self.cell_start[row + (ci + 2).min(self.nx)] as usize;
            for &k in &self.sorted[lo..hi] {
                f(k as usize);
            }
        }
    }
}

/// Pushes every pair of particles closer than `2·radius` apart, `iterations` times.
///
/// Positions are updated in place (Gauss–Seidel), so later pairs see earlier corrections; the
/// hash is built once per call from the starting positions, as in Müller's demo.
pub fn separate_particles(
    hash: &mut ParticleHash,
    positions: &mut [Vec2],
    radius: f32,
    iterations: u32,
) {
    if iterations == 0 || positions.len() < 2 {
        return;
    }
    hash.build(positions);
    let min_dist = 2.0 * radius;
    let min_dist2 = min_dist * min_dist;
    for _ in 0..iterations {
        for a in 0..positions.len() {
            let pa = positions[a];
            hash.for_each_near(pa, |b| {
                if b == a {
                    return;
                }
                let d = positions[b] - positions[a];
                let d2 = d.length_squared();
                if d2 >= min_dist2 || d2 == 0.0 {
                    return;
                }
                let dist = d2.sqrt();
                let push = d * (0.5 * (min_dist - dist) / dist);
                positions[a] -= push;
                positions[b] += push;
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counting_sort_groups_every_particle_once() {
        let positions: Vec<Vec2> = (0..500)
            .map(|k| Vec2::new((k * 37 % 101) as f32 * 0.01, (k * 53 % 97) as f32 * 0.01))
            .collect();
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
    fn overlapping_pair_ends_one_diameter_apart() {
        let mut positions = vec![Vec2::new(0.5, 0.5), Vec2::new(0.51, 0.5)];
        let mut hash = ParticleHash::new(Vec2::splat(1.0), 0.022);
        separate_particles(&mut hash, &mut positions, 0.01, 1);
        let d = positions[0].distance(positions[1]);
        assert!((d - 0.02).abs() < 1e-6, "distance {d}");
        // The centre of mass does not move.
        assert!(((positions[0] + positions[1]) * 0.5 - Vec2::new(0.505, 0.5)).length() < 1e-6);
    }
}
