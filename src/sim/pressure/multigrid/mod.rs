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
//!   sweep can be cut into bands of rows on any executor with bit-identical results (one band a
//!   thread, holding equal shares of the level's fluid: `smooth::bands_of`); restriction
//!   forms each coarse row alone from the four fine rows that reach it, and prolongation each
//!   fine row from its two coarse rows (`transfers.rs`: dense rows, with the few stencils that
//!   bend at solids added after). Only levels big enough to pay
//!   for the hand-off run on the executor (on the solve's team, the finest at res 200).
//! - **Cut faces.** Where obstacles cut faces (Batty et al. 2007), the finest level is the cut
//!   operator: its few rows in the obstacles' boxes carry their faces' open shares, and the
//!   half-sweeps and the residual redo those cells after the dense stencil. The coarse levels
//!   stay voxelised (the vote of the finest cell kinds); the cycle is still symmetric, because
//!   the cut operator is.
//! - **Built every projection** (`build.rs`): the finest level is the system itself; coarser ones
//!   come from the children's votes. The passes over the big levels (the finest level's stencil
//!   and fluid list, the votes and the bent stencils) run in bands on the executor and join
//!   their lists in order, so the levels are the same on any.

mod build;
mod smooth;
mod transfers;

use crate::sim::parallel::Executor;
use crate::sim::pressure::CutRow;
use smooth::{clear_x, residual, sweep_pair};
use transfers::{prolong, restrict};

/// Pre- and post-smoothing sweeps (each a red and a black half-sweep) per level.
const SMOOTHING: usize = 2;
/// Mirrored sweep pairs on the coarsest level.
const COARSE_SWEEPS: usize = 12;
/// Levels stop when a level would have fewer fluid cells than this (or fewer than 4 cells across).
const COARSEST_CELLS: usize = 64;
/// Pieces a parallel kernel is cut into, at most (the smoother's bands are one a thread, up to
/// this); results do not depend on it.
const PIECES: usize = 16;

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
    /// Whether the 3×3 block around a cell holds a solid cell: where a finer cell whose parent
    /// this is has a bent interpolation stencil. Built for coarse levels only.
    near_solid: Vec<bool>,
    /// Scratch for `near_solid`: the dilation along the rows.
    along_solid: Vec<bool>,
    /// The weights of `cells` whose interpolation stencils on the next coarser level bend at
    /// its solid cells ([`transfers::bends`]), found once per build, in cell order.
    bends: Vec<transfers::Bend>,
    /// Rows of partial sums for the restriction into this level, one per band of rows.
    sums: Vec<f32>,
    /// The rows that obstacles cut, in index order (the finest level only; none while no
    /// obstacle cuts faces): the half-sweeps and the residual run the dense stencil and then
    /// redo these cells with their open shares, so the finest level smooths the cut operator.
    cut: Vec<CutRow>,
}

/// The level hierarchy, rebuilt every projection and reused between them.
#[derive(Clone, Debug, Default)]
pub struct Multigrid {
    levels: Vec<Level>,
    used: usize,
    /// Scratch for the finest level's build on several threads: each band's fluid cells.
    lists: Vec<Vec<u32>>,
    /// The same for the bends of the levels built on several threads.
    bend_lists: Vec<Vec<transfers::Bend>>,
}

/// `lists` one after another into `out`, which they replace: how the passes of the build that
/// run in bands join the bands' lists in order.
fn join_lists<T: Copy>(lists: &[Vec<T>], out: &mut Vec<T>) {
    out.clear();
    for list in lists {
        out.extend_from_slice(list);
    }
}

/// Coarse index of fine index `i` (coarse cell `I ≥ 1` covers fine cells `2I − 2` and `2I − 1`).
#[inline]
fn parent(i: usize) -> usize {
    i / 2 + 1
}

impl Multigrid {
    /// Levels in use (1 means no coarsening: the V-cycle is smoothing only).
    pub fn depth(&self) -> usize {
        self.used
    }

    /// `z ← M⁻¹·r`: one V-cycle from zero. `r` and `z` are fine-grid vectors, zero outside the
    /// fluid.
    #[cfg(test)]
    pub fn apply(&mut self, r: &[f32], z: &mut [f32], exec: &impl Executor) {
        let fine = &mut self.levels[0];
        fine.b.copy_from_slice(r);
        self.cycle(0, exec);
        z.copy_from_slice(&self.levels[0].x);
    }

    /// One V-cycle from zero for the fine-grid vector `r` (zero outside the fluid), which the
    /// cycle borrows as its right-hand side and hands back unchanged; `M⁻¹·r` is then
    /// [`Multigrid::solution`].
    pub fn apply_in_place(&mut self, r: &mut Vec<f32>, exec: &impl Executor) {
        assert_eq!(r.len(), self.levels[0].x.len(), "r is a fine-grid vector");
        std::mem::swap(&mut self.levels[0].b, r);
        self.cycle(0, exec);
        std::mem::swap(&mut self.levels[0].b, r);
    }

    /// The last V-cycle's result on the fine grid (zero outside the fluid).
    pub fn solution(&self) -> &[f32] {
        &self.levels[0].x
    }

    fn cycle(&mut self, l: usize, exec: &impl Executor) {
        let last = l + 1 == self.used;
        {
            let level = &mut self.levels[l];
            // `x` is zero outside the fluid, so clearing it whole is clearing its fluid cells,
            // as dense stores instead of one scattered store a cell.
            clear_x(level, exec);
            let sweeps = if last { COARSE_SWEEPS } else { SMOOTHING };
            for _ in 0..sweeps {
                sweep_pair(level, true, exec);
            }
            if last {
                for _ in 0..sweeps {
                    sweep_pair(level, false, exec);
                }
                return;
            }
            residual(level, exec);
        }
        {
            let (done, rest) = self.levels.split_at_mut(l + 1);
            restrict(&done[l], &mut rest[0], exec);
        }
        self.cycle(l + 1, exec);
        {
            let (done, rest) = self.levels.split_at_mut(l + 1);
            prolong(&rest[0], &mut done[l], exec);
        }
        let level = &mut self.levels[l];
        for _ in 0..SMOOTHING {
            sweep_pair(level, false, exec);
        }
    }
}

#[cfg(test)]
pub(in crate::sim::pressure) mod tests_support {
    use crate::sim::CellType;
    use crate::sim::pressure::{CutRow, PressureSystem};

    /// The cells with an equation, in index order.
    pub(in crate::sim::pressure) fn fluid_of(system: &PressureSystem) -> Vec<u32> {
        (0..system.diag.len() as u32)
            .filter(|&c| system.diag[c as usize] > 0.0)
            .collect()
    }

    /// Sets `system`'s stencil from `types` again (after a test has changed cells): at each
    /// fluid cell the count of neighbours that are not solid, and its inverse; zero elsewhere.
    pub(in crate::sim::pressure) fn restencil(system: &mut PressureSystem, types: &[CellType]) {
        let nx = system.nx;
        for c in 0..types.len() {
            system.diag[c] = 0.0;
            if types[c] == CellType::Fluid {
                let open = |k: usize| (types[k] != CellType::Solid) as u32 as f32;
                system.diag[c] = open(c - 1) + open(c + 1) + open(c - nx) + open(c + nx);
            }
            system.inv_diag[c] = if system.diag[c] > 0.0 {
                1.0 / system.diag[c]
            } else {
                0.0
            };
        }
    }

    /// A [`pool`] 150 cells deep (`nx × ny` at least 140 × 160) with a solid block, 60 one-cell
    /// air pockets inside the water and the cells `solid` made solid: bent interpolation stencils
    /// and spans with holes, on every level. Its stencil is set again from the changed cells.
    pub(in crate::sim::pressure) fn obstructed_pool(
        nx: usize,
        ny: usize,
        solid: &[usize],
    ) -> (PressureSystem, Vec<CellType>) {
        let (mut system, mut types) = pool(nx, ny, 150);
        for j in 40..61 {
            for i in 90..131 {
                types[i + j * nx] = CellType::Solid;
            }
        }
        for &c in solid {
            types[c] = CellType::Solid;
        }
        for k in 0..60 {
            types[(11 + k * 17) % (nx - 2) + 1 + (10 + k % 130) * nx] = CellType::Air;
        }
        restencil(&mut system, &types);
        (system, types)
    }

    /// Gives the faces of the cells in columns `i0..i1` and rows `j0..j1` open shares between
    /// 0.05 and 1, as an obstacle would, and fills `system`'s cut operator to match: its
    /// diagonal the open shares of the faces to cells that are not solid, its rows those with a
    /// face cut.
    pub(in crate::sim::pressure) fn cut_faces_of(
        system: &mut PressureSystem,
        types: &[CellType],
        (i0, i1): (usize, usize),
        (j0, j1): (usize, usize),
    ) {
        let (nx, n) = (system.nx, system.diag.len());
        let (mut open_u, mut open_v) = (vec![1.0; n], vec![1.0; n]);
        for j in j0..j1 {
            for i in i0..i1 {
                let c = i + j * nx;
                open_u[c] = 0.05 + (c * 37 % 19) as f32 / 20.0;
                open_v[c] = 0.05 + (c * 53 % 19) as f32 / 20.0;
            }
        }
        let op = &mut system.cut;
        op.rows.clear();
        for c in (0..n).filter(|&c| system.diag[c] > 0.0) {
            let open = [open_u[c], open_u[c + 1], open_v[c], open_v[c + nx]];
            if open == [1.0; 4] {
                continue;
            }
            let to = [c - 1, c + 1, c - nx, c + nx];
            let weight = |k: usize| {
                if types[to[k]] == CellType::Solid {
                    0.0
                } else {
                    open[k]
                }
            };
            let diag: f32 = (0..4).map(weight).sum();
            op.rows.push(CutRow {
                cell: c as u32,
                open,
                diag,
                inv_diag: 1.0 / diag,
            });
        }
    }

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
    use super::tests_support::{cut_faces_of, fluid_of, pool};
    use super::*;
    use crate::sim::CellType;
    use crate::sim::parallel::{ScopedThreads, Serial};
    use crate::sim::pressure::PressureSystem;
    use crate::sim::team::Team;

    #[test]
    fn v_cycle_is_symmetric_so_cg_may_use_it() {
        let (nx, ny) = (75, 59);
        let (system, types) = pool(nx, ny, 40);
        assert_symmetric_positive(&system, &types);
    }

    #[test]
    fn v_cycle_with_cut_faces_is_symmetric_and_reads_the_open_shares() {
        let (nx, ny) = (75, 59);
        let (voxel, types) = pool(nx, ny, 40);
        let mut system = voxel.clone();
        cut_faces_of(&mut system, &types, (20, 41), (10, 31));
        assert!(
            system.cut.rows.len() > 400,
            "{} cut rows",
            system.cut.rows.len()
        );
        assert_symmetric_positive(&system, &types);
        // The finest level smooths the cut operator, not the voxelised one.
        let b = pattern(&voxel, 5);
        let cycle = |system: &PressureSystem| {
            let mut mg = Multigrid::default();
            mg.build(system, &types, &fluid_of(system), ny);
            let mut x = vec![0.0; nx * ny];
            mg.apply(&b, &mut x, &Serial);
            x
        };
        let (cut, plain) = (cycle(&system), cycle(&voxel));
        let c = system.cut.rows[200].cell as usize;
        assert!(
            (cut[c] - plain[c]).abs() > 1e-3 * plain[c].abs(),
            "{} {}",
            cut[c],
            plain[c]
        );
        // Far from the cut faces the two cycles agree closely (they share the coarse levels).
        let far = 60 + 35 * nx;
        assert!(
            (cut[far] - plain[far]).abs() < 0.05 * plain[far].abs(),
            "{} {}",
            cut[far],
            plain[far]
        );
    }

    /// `c mod k` at each cell of `system` with an equation, zero elsewhere: a right-hand side.
    fn pattern(system: &PressureSystem, k: usize) -> Vec<f32> {
        (0..system.diag.len())
            .map(|c| {
                if system.diag[c] > 0.0 {
                    (c % k) as f32
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// `M⁻¹` of a V-cycle built for `system` is symmetric and positive on random vectors.
    fn assert_symmetric_positive(system: &PressureSystem, types: &[CellType]) {
        let (nx, ny) = (system.nx, types.len() / system.nx);
        let mut mg = Multigrid::default();
        mg.build(system, types, &fluid_of(system), ny);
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
            mg.build(&system, &types, &fluid_of(&system), ny);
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
    fn a_v_cycle_is_the_same_bits_on_every_executor() {
        let (nx, ny) = (260, 200);
        let (voxel, types) = super::tests_support::obstructed_pool(nx, ny, &[]);
        // And with faces cut across the bands' first and last rows.
        let mut cut = voxel.clone();
        cut_faces_of(&mut cut, &types, (1, nx - 1), (5, 150));
        let b = pattern(&voxel, 7);
        for (label, system) in [("voxelised", &voxel), ("cut", &cut)] {
            let cycle = |exec: &dyn Fn(&mut Multigrid, &mut Vec<f32>)| {
                let mut mg = Multigrid::default();
                mg.build(system, &types, &fluid_of(system), ny);
                assert!(mg.depth() >= 4, "{} levels", mg.depth());
                // The finest level is cut into bands on a fine-grained executor.
                assert!(mg.levels[0].span_cells >= smooth::FINE_GRAINED_SPAN);
                let mut x = vec![0.0; nx * ny];
                exec(&mut mg, &mut x);
                x.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
            };
            let serial = cycle(&|mg, x| mg.apply(&b, x, &Serial));
            assert!(serial.iter().any(|&v| v != 0), "the cycle did nothing");
            let (two, three) = (Team::new(2), Team::new(3));
            for (name, bits) in [
                (
                    "scoped threads",
                    cycle(&|mg, x| mg.apply(&b, x, &ScopedThreads)),
                ),
                ("a team of two", cycle(&|mg, x| mg.apply(&b, x, &two))),
                ("a team of three", cycle(&|mg, x| mg.apply(&b, x, &three))),
            ] {
                assert!(bits == serial, "{label}: {name} differs from one thread");
            }
        }
    }
}
