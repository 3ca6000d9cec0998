//! A geometric multigrid V-cycle as the preconditioner of conjugate gradients (MGPCG).
//!
//! McAdams, Sifakis & Teran, *A parallel multigrid Poisson solver for fluids simulation on large
//! grids* (SCA 2010): one V-cycle is a symmetric, nearly resolution-independent approximation of
//! `A⁻¹`, so CG preconditioned with it needs a handful of iterations at any resolution, where
//! MIC(0)'s count grows with the grid (and its triangular solves cannot run in parallel).
//!
//! - **Levels.** Each coarser level halves the cells. A coarse cell is *air* (pressure zero) if any
//!   of its four children is air, else *fluid* if any child is fluid, else *solid*, as McAdams et
//!   al. do: Dirichlet conditions win, so the coarse free surface never sinks into the water. Every
//!   level is re-discretised with the same 5-point stencil as the finest (`diag` = open
//!   neighbours, `−1` to each fluid neighbour). Levels carry a ring of solid cells, so stencils need
//!   no bounds checks.
//! - **Transfers.** Prolongation `P` is bilinear (weights 9/16, 3/16, 3/16, 1/16 from the four
//!   nearest coarse cells) and restriction is its transpose `Pᵀ`. With spacing `2h` the
//!   re-discretised operator is four times the fine one, and `Pᵀ` sums four times the weight an
//!   average would, so no further scaling is needed.
//! - **Smoothing.** Red-black Gauss–Seidel: red then black before the coarse correction, black
//!   then red after it. With `R = Pᵀ` and a coarsest solve of equally mirrored sweeps, the V-cycle
//!   is a symmetric linear operator, which CG requires.
//! - **Parallel and deterministic.** Within one colour no cell reads another of its colour, so a
//!   sweep can be cut into chunks on any executor with bit-identical results; restriction and
//!   prolongation gather per output cell. Only levels big enough to pay for the hand-off run on
//!   the executor.

mod smooth;
mod transfers;

use super::PressureSystem;
use crate::sim::CellType;
use crate::sim::parallel::Executor;
use smooth::{residual, sweep};
use transfers::{prolong, restrict, stencil};

/// Pre- and post-smoothing sweeps (each a red and a black half-sweep) per level.
const SMOOTHING: usize = 2;
/// Mirrored sweep pairs on the coarsest level.
const COARSE_SWEEPS: usize = 12;
/// Levels stop when a level would have fewer fluid cells than this (or fewer than 4 cells across).
const COARSEST_CELLS: usize = 64;
/// Pieces a parallel kernel is cut into (results do not depend on it).
const PIECES: usize = 8;

// Cell kinds are bit flags, so a coarse cell's vote is the OR of its children's.
const FLUID: u8 = 1;
const AIR: u8 = 2;
const SOLID: u8 = 4;

/// One grid level: its cell kinds, stencil and vectors.
#[derive(Clone, Debug, Default)]
struct Level {
    nx: usize,
    ny: usize,
    kind: Vec<u8>,
    /// Zero outside the fluid.
    diag: Vec<f32>,
    /// Zero outside the fluid, so a dense update leaves non-fluid cells at zero.
    inv_diag: Vec<f32>,
    /// Fluid cells in row order.
    cells: Vec<u32>,
    /// For each row, the columns `[lo, hi)` from its first fluid cell to just past its last
    /// (`lo == hi` for a row without fluid): what the smoothing kernels sweep.
    spans: Vec<[u32; 2]>,
    /// The spans' lengths, summed.
    span_cells: usize,
    x: Vec<f32>,
    b: Vec<f32>,
    r: Vec<f32>,
    /// For each of `cells`, the four cells of the next coarser level it interpolates from
    /// ([`stencil`]), found once per build instead of once per transfer.
    links: Vec<[u32; 4]>,
}

impl Level {
    fn resize(&mut self, nx: usize, ny: usize) {
        self.nx = nx;
        self.ny = ny;
        let n = nx * ny;
        self.kind.clear();
        self.kind.resize(n, SOLID);
        // `x`, the stencil and `b` are read across each row's span, so they are zero outside the
        // fluid; `r` is written across the spans before it is read.
        for v in [&mut self.x, &mut self.diag, &mut self.inv_diag] {
            v.clear();
            v.resize(n, 0.0);
        }
        for v in [&mut self.b, &mut self.r] {
            v.resize(n, 0.0);
        }
    }

    /// Builds the stencil, the fluid cell list and the row spans from `kind`.
    fn build_stencil(&mut self) {
        self.build_cells(None);
    }

    /// The fluid cell list and the row spans from `kind`, with the stencil counted from the
    /// open neighbours, or copied from `given` (`diag`, `1 / diag`, non-zero at every fluid
    /// cell).
    fn build_cells(&mut self, given: Option<(&[f32], &[f32])>) {
        // `1 / n` for the neighbour counts a re-discretised level can have: the quotients the
        // division would give, without its latency in the loop.
        const INV: [f32; 5] = [0.0, 1.0, 1.0 / 2.0, 1.0 / 3.0, 1.0 / 4.0];
        let nx = self.nx;
        self.cells.clear();
        self.spans.clear();
        self.spans.resize(self.ny, [0, 0]);
        self.span_cells = 0;
        for j in 1..self.ny - 1 {
            let (mut lo, mut hi) = (0, 0);
            let row = j * nx;
            for i in 1..nx - 1 {
                let c = row + i;
                if self.kind[c] != FLUID {
                    continue;
                }
                if let Some((diag, inv)) = given {
                    self.diag[c] = diag[c];
                    self.inv_diag[c] = inv[c];
                } else {
                    let k = &self.kind;
                    let open = |k: u8| (k != SOLID) as usize;
                    let count = open(k[c - 1]) + open(k[c + 1]) + open(k[c - nx]) + open(k[c + nx]);
                    if count == 0 {
                        // Walled in on all sides: no equation.
                        self.kind[c] = SOLID;
                        continue;
                    }
                    self.diag[c] = count as f32;
                    self.inv_diag[c] = INV[count];
                }
                self.cells.push(c as u32);
                if lo == hi {
                    lo = i;
                }
                hi = i + 1;
            }
            self.spans[j] = [lo as u32, hi as u32];
            self.span_cells += hi - lo;
        }
    }
}

/// The level hierarchy, rebuilt every projection and reused between them.
#[derive(Clone, Debug, Default)]
pub struct Multigrid {
    levels: Vec<Level>,
    used: usize,
}

/// Coarse index of fine index `i` (coarse cell `I ≥ 1` covers fine cells `2I − 2` and `2I − 1`).
#[inline]
fn parent(i: usize) -> usize {
    i / 2 + 1
}

impl Multigrid {
    /// Builds the levels for the system of the fine grid (`cell_type` with `system`'s stencil).
    pub fn build(&mut self, system: &PressureSystem, cell_type: &[CellType], ny: usize) {
        let nx = system.nx;
        assert_eq!(
            system.inv_diag.len(),
            system.diag.len(),
            "the system's 1/diag is built"
        );
        if self.levels.is_empty() {
            self.levels.push(Level::default());
        }
        {
            let fine = &mut self.levels[0];
            fine.resize(nx, ny);
            for (k, (&t, &d)) in fine.kind.iter_mut().zip(cell_type.iter().zip(&system.diag)) {
                *k = match t {
                    CellType::Fluid if d > 0.0 => FLUID,
                    CellType::Air => AIR,
                    _ => SOLID,
                };
            }
            // The finest level is the system itself (its air faces may carry ghost-fluid
            // weights), not a re-discretisation; its fluid cells all have `diag > 0`.
            fine.build_cells(Some((&system.diag, &system.inv_diag)));
        }
        let mut used = 1;
        loop {
            let (fnx, fny, fluid) = {
                let f = &self.levels[used - 1];
                (f.nx, f.ny, f.cells.len())
            };
            let (cnx, cny) = (fnx.div_ceil(2) + 2, fny.div_ceil(2) + 2);
            if fluid < COARSEST_CELLS * 4 || cnx < 6 || cny < 6 {
                break;
            }
            if self.levels.len() == used {
                self.levels.push(Level::default());
            }
            let (done, rest) = self.levels.split_at_mut(used);
            let (fine, coarse) = (&done[used - 1], &mut rest[0]);
            let fine: &Level = fine;
            coarse.resize(cnx, cny);
            // Children vote: any air makes the parent air, else any fluid makes it fluid. Coarse
            // cell `I ≥ 1` covers fine cells `2I − 2` and `2I − 1` (see `parent`); the ring and
            // cells without children stay solid.
            // A repeated child (past the fine grid's last row or column) changes no OR.
            const VOTE: [u8; 8] = {
                let mut t = [SOLID; 8];
                let mut v = 0;
                while v < 8 {
                    t[v] = if v as u8 & AIR != 0 {
                        AIR
                    } else if v as u8 & FLUID != 0 {
                        FLUID
                    } else {
                        SOLID
                    };
                    v += 1;
                }
                t
            };
            for cj in 1..cny - 1 {
                let (j0, j1) = (2 * cj - 2, (2 * cj - 1).min(fny - 1));
                if j0 >= fny {
                    break;
                }
                let (r0, r1) = (&fine.kind[j0 * fnx..][..fnx], &fine.kind[j1 * fnx..][..fnx]);
                let out = &mut coarse.kind[cj * cnx..][..cnx];
                for (ci, k) in out.iter_mut().enumerate().take(cnx - 1).skip(1) {
                    let (i0, i1) = (2 * ci - 2, (2 * ci - 1).min(fnx - 1));
                    *k = VOTE[((r0[i0] | r0[i1] | r1[i0] | r1[i1]) & 7) as usize];
                }
            }
            coarse.build_stencil();
            let fine = &mut done[used - 1];
            fine.links.clear();
            // Row order, as `cells` was built.
            for j in 1..fny - 1 {
                let [lo, hi] = fine.spans[j].map(|v| v as usize);
                for i in lo..hi {
                    if fine.kind[i + j * fnx] == FLUID {
                        fine.links.push(stencil(i, j, coarse).map(|k| k as u32));
                    }
                }
            }
            debug_assert_eq!(fine.links.len(), fine.cells.len());
            used += 1;
        }
        self.used = used;
    }

    /// Levels in use (1 means no coarsening: the V-cycle is smoothing only).
    pub fn depth(&self) -> usize {
        self.used
    }

    /// `z ← M⁻¹·r`: one V-cycle from zero. `r` and `z` are fine-grid vectors, zero outside the
    /// fluid.
    pub fn apply(&mut self, r: &[f32], z: &mut [f32], exec: &impl Executor) {
        let fine = &mut self.levels[0];
        fine.b.copy_from_slice(r);
        self.cycle(0, exec);
        z.copy_from_slice(&self.levels[0].x);
    }

    fn cycle(&mut self, l: usize, exec: &impl Executor) {
        let last = l + 1 == self.used;
        {
            let level = &mut self.levels[l];
            for &c in &level.cells {
                level.x[c as usize] = 0.0;
            }
            let sweeps = if last { COARSE_SWEEPS } else { SMOOTHING };
            for _ in 0..sweeps {
                sweep(level, true, exec);
                sweep(level, false, exec);
            }
            if last {
                for _ in 0..sweeps {
                    sweep(level, false, exec);
                    sweep(level, true, exec);
                }
                return;
            }
            residual(level, exec);
        }
        {
            let (done, rest) = self.levels.split_at_mut(l + 1);
            restrict(&done[l], &mut rest[0]);
        }
        self.cycle(l + 1, exec);
        {
            let (done, rest) = self.levels.split_at_mut(l + 1);
            prolong(&rest[0], &mut done[l], exec);
        }
        let level = &mut self.levels[l];
        for _ in 0..SMOOTHING {
            sweep(level, false, exec);
            sweep(level, true, exec);
        }
    }
}

#[cfg(test)]
pub(in crate::sim::pressure) mod tests_support {
    use super::*;

    /// A `w × h` block of fluid with air above, in a grid with a solid ring.
    pub(in crate::sim::pressure) fn pool(
        nx: usize,
        ny: usize,
        depth: usize,
    ) -> (PressureSystem, Vec<CellType>) {
        let mut types = vec![CellType::Air; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let c = i + j * nx;
                if i == 0 || j == 0 || i == nx - 1 || j == ny - 1 {
                    types[c] = CellType::Solid;
                } else if j <= depth {
                    types[c] = CellType::Fluid;
                }
            }
        }
        let mut system = PressureSystem {
            nx,
            diag: vec![0.0; nx * ny],
            rhs: vec![0.0; nx * ny],
            ..Default::default()
        };
        for c in 0..nx * ny {
            if types[c] == CellType::Fluid {
                let open = |k: usize| (types[k] != CellType::Solid) as u32 as f32;
                system.diag[c] = open(c - 1) + open(c + 1) + open(c - nx) + open(c + nx);
            }
        }
        system.inv_diag = system
            .diag
            .iter()
            .map(|&d| if d > 0.0 { 1.0 / d } else { 0.0 })
            .collect();
        (system, types)
    }
}

#[cfg(test)]
mod tests {
    use super::tests_support::pool;
    use super::*;
    use crate::sim::parallel::{ScopedThreads, Serial};

    #[test]
    fn v_cycle_is_symmetric_so_cg_may_use_it() {
        let (nx, ny) = (75, 59);
        let (system, types) = pool(nx, ny, 40);
        let mut mg = Multigrid::default();
        mg.build(&system, &types, ny);
        assert!(mg.depth() >= 3, "only {} levels", mg.depth());
        let vec_of = |seed: usize| -> Vec<f32> {
            (0..nx * ny)
                .map(|c| {
                    if types[c] == CellType::Fluid {
                        ((c * seed) % 17) as f32 / 17.0 - 0.5
                    } else {
                        0.0
                    }
                })
                .collect()
        };
        let (a, b) = (vec_of(7), vec_of(13));
        let (mut ma, mut mb) = (vec![0.0; nx * ny], vec![0.0; nx * ny]);
        mg.apply(&a, &mut ma, &Serial);
        mg.apply(&b, &mut mb, &Serial);
        let dot = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(x, y)| (x * y) as f64).sum::<f64>();
        let (ab, ba) = (dot(&b, &ma), dot(&a, &mb));
        assert!(
            (ab - ba).abs() < 1e-4 * ab.abs().max(1.0),
            "bᵀMa {ab} vs aᵀMb {ba}"
        );
        // And positive: aᵀMa > 0.
        assert!(dot(&a, &ma) > 0.0);
    }

    #[test]
    fn v_cycles_converge_at_the_same_rate_at_any_resolution() {
        // As a stationary iteration x ← x + M(b − Ax), each V-cycle should cut the residual by a
        // factor that does not grow with the grid (Gauss–Seidel alone slows down as 1/N²).
        let mut rates = Vec::new();
        for (nx, ny) in [(34, 26), (130, 98), (258, 194)] {
            let (system, types) = pool(nx, ny, ny * 2 / 3);
            let mut mg = Multigrid::default();
            mg.build(&system, &types, ny);
            let cells: Vec<usize> = (0..nx * ny).filter(|&c| system.diag[c] > 0.0).collect();
            let b: Vec<f32> = (0..nx * ny)
                .map(|c| if system.diag[c] > 0.0 { 1.0 } else { 0.0 })
                .collect();
            let mut x = vec![0.0; nx * ny];
            let mut r = b.clone();
            let mut z = vec![0.0; nx * ny];
            let norm = |r: &[f32]| {
                cells
                    .iter()
                    .map(|&c| (r[c] as f64).powi(2))
                    .sum::<f64>()
                    .sqrt()
            };
            let first = norm(&r);
            let cycles = 8;
            for _ in 0..cycles {
                mg.apply(&r, &mut z, &Serial);
                for &c in &cells {
                    x[c] += z[c];
                }
                for &c in &cells {
                    r[c] = b[c] - system.apply(&x, c);
                }
            }
            let rate = (norm(&r) / first).powf(1.0 / cycles as f64);
            rates.push(rate);
        }
        // As a solver on its own the cycle is slow near the free surface, where the coarse
        // levels' air cells sit up to a cell lower than the fine ones (McAdams et al. smooth
        // extra there); what CG needs is that the rate does not degrade with resolution.
        for (rate, size) in rates.iter().zip(["34×26", "130×98", "258×194"]) {
            assert!(*rate < 0.8, "{size}: {rate:.3} per V-cycle ({rates:?})");
        }
        assert!(
            rates[2] < rates[0] + 0.05,
            "rate grows with resolution: {rates:?}"
        );
    }

    #[test]
    fn parallel_sweeps_match_serial_bit_for_bit() {
        let (nx, ny) = (260, 200);
        let (system, types) = pool(nx, ny, 150);
        let b: Vec<f32> = (0..nx * ny)
            .map(|c| {
                if system.diag[c] > 0.0 {
                    (c % 7) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let mut out = Vec::new();
        for threaded in [false, true] {
            let mut mg = Multigrid::default();
            mg.build(&system, &types, ny);
            let mut x = vec![0.0; nx * ny];
            if threaded {
                mg.apply(&b, &mut x, &ScopedThreads);
            } else {
                mg.apply(&b, &mut x, &Serial);
            }
            out.push(x);
        }
        assert_eq!(out[0], out[1]);
    }
}
