//! Preconditioned conjugate gradients, with a multigrid V-cycle or MIC(0) as the preconditioner.
//!
//! Bridson, *Fluid Simulation for Computer Graphics* (2nd ed., §5.4): the Poisson matrix is
//! symmetric positive definite on any fluid region that touches air, so CG converges. MIC(0)
//! (modified incomplete Cholesky, tuning constant τ = 0.97, safety σ = 0.25) cuts the iteration
//! count to roughly the square root of plain CG's, but its triangular solves are serial and its
//! count still grows with the grid. A multigrid V-cycle ([`super::multigrid`], McAdams et al.
//! 2010) keeps the count nearly flat and runs in parallel. The solve is warm-started from the
//! previous step's pressure and stops when the largest residual falls below
//! `tolerance × max|b|`.
//!
//! All vectors are full-grid arrays kept at zero outside the fluid, so the stencils need no
//! branches; only fluid cells are visited.
//!
//! The vector loops run in [`CHUNKS`] runs of fluid cells ([`CellChunks`]). The cells are in
//! index order, so each run writes one contiguous stretch of each vector, and dot products are
//! summed per run and then in run order: the same result on any number of threads.

use super::PressureSystem;
use super::multigrid::Multigrid;
use crate::sim::parallel::{CHUNKS, Executor, Job, Serial, chunk_bounds, split_at_bounds};
use crate::sim::{CellType, Preconditioner};

/// Fluid cells below which the vector loops stay on the calling thread (handing eight short
/// loops to the pool would cost more than they take).
const PARALLEL_FLUID: usize = 16_384;

/// The fluid cells cut into [`CHUNKS`] runs, with the stretch of grid indices each run lies in.
#[derive(Clone, Copy, Debug)]
struct CellChunks {
    /// Run `k` is `fluid_cells[cells[k]..cells[k + 1]]`.
    cells: [usize; CHUNKS + 1],
    /// ...and its cells' indices lie in `grid[k]..grid[k + 1]`.
    grid: [usize; CHUNKS + 1],
    /// Whether the runs go to the executor.
    parallel: bool,
}

impl CellChunks {
    fn new(fluid_cells: &[u32], n: usize, threads: usize) -> Self {
        let cells = chunk_bounds(fluid_cells.len());
        let mut grid = [n; CHUNKS + 1];
        grid[0] = 0;
        for k in 1..CHUNKS {
            grid[k] = fluid_cells.get(cells[k]).map_or(n, |&c| c as usize);
        }
        Self {
            cells,
            grid,
            parallel: threads > 1 && fluid_cells.len() >= PARALLEL_FLUID,
        }
    }

    /// Run `k`'s fluid cells, and the grid index its stretch of each vector starts at.
    fn run_of<'a>(&self, fluid_cells: &'a [u32], k: usize) -> (&'a [u32], usize) {
        (&fluid_cells[self.cells[k]..self.cells[k + 1]], self.grid[k])
    }

    fn run(&self, exec: &impl Executor, jobs: Vec<Job>) {
        if self.parallel {
            exec.run(jobs);
        } else {
            Serial.run(jobs);
        }
    }

    /// `Σ f(c)` over the fluid cells, summed per run and then in run order.
    fn sum(
        &self,
        exec: &impl Executor,
        fluid_cells: &[u32],
        f: impl Fn(usize) -> f64 + Sync,
    ) -> f64 {
        let mut parts = [0.0f64; CHUNKS];
        let f = &f;
        let jobs: Vec<Job> = parts
            .iter_mut()
            .enumerate()
            .map(|(k, part)| {
                let (run, _) = self.run_of(fluid_cells, k);
                Box::new(move || *part = run.iter().map(|&c| f(c as usize)).sum()) as Job
            })
            .collect();
        self.run(exec, jobs);
        parts.iter().sum()
    }
}

const TUNING: f32 = 0.97;
const SAFETY: f32 = 0.25;

/// Scratch vectors of the solve, reused between steps.
#[derive(Clone, Debug, Default)]
pub struct PcgBuffers {
    precon: Vec<f32>,
    residual: Vec<f32>,
    aux: Vec<f32>,
    search: Vec<f32>,
    multigrid: Multigrid,
}

/// What the solve aims for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PcgSettings {
    /// Relative max-norm residual to reach.
    pub tolerance: f32,
    /// Iteration cap.
    pub max_iterations: u32,
    /// Which preconditioner.
    pub preconditioner: Preconditioner,
}

/// The fine grid's cell types and height, for the multigrid levels.
#[derive(Clone, Copy, Debug)]
pub struct GridShape<'a> {
    /// Cell types of the fine grid.
    pub cell_type: &'a [CellType],
    /// Cells up.
    pub ny: usize,
}

/// How a PCG solve ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PcgOutcome {
    /// Iterations taken (0 if the warm start was already good enough).
    pub iterations: u32,
    /// Final residual relative to the right-hand side, max norm.
    pub residual: f32,
}

fn max_abs(x: &[f32], cells: &[u32]) -> f32 {
    cells
        .iter()
        .map(|&c| x[c as usize].abs())
        .fold(0.0, f32::max)
}

/// Solves `A·p = b` for the fluid cells, starting from the values already in `pressure`.
pub fn solve_pcg(
    system: &PressureSystem,
    buffers: &mut PcgBuffers,
    pressure: &mut [f32],
    fluid_cells: &[u32],
    shape: GridShape,
    settings: PcgSettings,
    exec: &impl Executor,
) -> PcgOutcome {
    let PcgSettings {
        tolerance,
        max_iterations,
        preconditioner,
    } = settings;
    let n = pressure.len();
    for v in [
        &mut buffers.precon,
        &mut buffers.residual,
        &mut buffers.aux,
        &mut buffers.search,
    ] {
        v.clear();
        v.resize(n, 0.0);
    }
    let b_max = max_abs(&system.rhs, fluid_cells);
    if b_max < 1e-12 {
        for &c in fluid_cells {
            pressure[c as usize] = 0.0;
        }
        return PcgOutcome {
            iterations: 0,
            residual: 0.0,
        };
    }
    let goal = tolerance * b_max;
    let PcgBuffers {
        precon,
        residual: r,
        aux: z,
        search: s,
        multigrid,
    } = buffers;

    for &c in fluid_cells {
        let c = c as usize;
        r[c] = system.rhs[c] - system.apply(pressure, c);
    }
    let mut r_max = max_abs(r, fluid_cells);
    if r_max <= goal {
        return PcgOutcome {
            iterations: 0,
            residual: r_max / b_max,
        };
    }
    match preconditioner {
        Preconditioner::Mic0 => build_preconditioner(system, fluid_cells, precon),
        Preconditioner::Multigrid => multigrid.build(system, shape.cell_type, shape.ny),
    }
    let precon = &*precon;
    let chunks = CellChunks::new(fluid_cells, n, exec.threads());
    let mut precondition = |r: &[f32], z: &mut [f32]| -> f64 {
        match preconditioner {
            Preconditioner::Mic0 => apply_preconditioner(system, fluid_cells, precon, r, z),
            Preconditioner::Multigrid => {
                multigrid.apply(r, z, exec);
                let z = &*z;
                chunks.sum(exec, fluid_cells, |c| z[c] as f64 * r[c] as f64)
            }
        }
    };
    let mut sigma = precondition(r, z);
    for &c in fluid_cells {
        s[c as usize] = z[c as usize];
    }
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        // z ← A·s, fused with s·z.
        let mut parts = [0.0f64; CHUNKS];
        {
            let s = &*s;
            let jobs: Vec<Job> = split_at_bounds(z, &chunks.grid)
                .into_iter()
                .zip(parts.iter_mut())
                .enumerate()
                .map(|(k, (z, part))| {
                    let (run, at) = chunks.run_of(fluid_cells, k);
                    Box::new(move || {
                        let mut sz = 0.0f64;
                        for &c in run {
                            let c = c as usize;
                            let q = system.apply(s, c);
                            z[c - at] = q;
                            sz += s[c] as f64 * q as f64;
                        }
                        *part = sz;
                    }) as Job
                })
                .collect();
            chunks.run(exec, jobs);
        }
        let sz: f64 = parts.iter().sum();
        if sz <= 0.0 {
            break;
        }
        let alpha = (sigma / sz) as f32;
        // p += α·s and r −= α·z, fused with max|r|.
        let mut maxima = [0.0f32; CHUNKS];
        {
            let (s, z) = (&*s, &*z);
            let jobs: Vec<Job> = split_at_bounds(pressure, &chunks.grid)
                .into_iter()
                .zip(split_at_bounds(r, &chunks.grid))
                .zip(maxima.iter_mut())
                .enumerate()
                .map(|(k, ((p, r), max))| {
                    let (run, at) = chunks.run_of(fluid_cells, k);
                    Box::new(move || {
                        for &c in run {
                            let c = c as usize;
                            p[c - at] += alpha * s[c];
                            r[c - at] -= alpha * z[c];
                            *max = max.max(r[c - at].abs());
                        }
                    }) as Job
                })
                .collect();
            chunks.run(exec, jobs);
        }
        r_max = maxima.iter().copied().fold(0.0, f32::max);
        if r_max <= goal {
            break;
        }
        let sigma_new = precondition(r, z);
        let beta = (sigma_new / sigma) as f32;
        {
            let z = &*z;
            let jobs: Vec<Job> = split_at_bounds(s, &chunks.grid)
                .into_iter()
                .enumerate()
                .map(|(k, s)| {
                    let (run, at) = chunks.run_of(fluid_cells, k);
                    Box::new(move || {
                        for &c in run {
                            let c = c as usize;
                            s[c - at] = z[c] + beta * s[c - at];
                        }
                    }) as Job
                })
                .collect();
            chunks.run(exec, jobs);
        }
        sigma = sigma_new;
    }
    PcgOutcome {
        iterations,
        residual: r_max / b_max,
    }
}

/// MIC(0) factor: `precon[c] = 1/√e_c`, zero outside the fluid.
fn build_preconditioner(system: &PressureSystem, fluid_cells: &[u32], precon: &mut [f32]) {
    let nx = system.nx;
    let fluid = |c: usize| system.diag[c] > 0.0;
    for &c in fluid_cells {
        let c = c as usize;
        let diag = system.diag[c];
        if diag == 0.0 {
            continue;
        }
        // Off-diagonals are −1 between fluid cells, so (A⁺·precon)² is precon².
        let left = if fluid(c - 1) { precon[c - 1] } else { 0.0 };
        let below = if fluid(c - nx) { precon[c - nx] } else { 0.0 };
        let left_up = if fluid(c - 1 + nx) { left * left } else { 0.0 };
        let below_right = if fluid(c - nx + 1) {
            below * below
        } else {
            0.0
        };
        let mut e = diag - left * left - below * below - TUNING * (left_up + below_right);
        if e < SAFETY * diag {
            e = diag;
        }
        precon[c] = 1.0 / e.sqrt();
    }
}

/// `z ← M⁻¹·r` by a forward then a backward triangular solve, in place in `z`; returns `z·r`.
fn apply_preconditioner(
    system: &PressureSystem,
    fluid_cells: &[u32],
    precon: &[f32],
    r: &[f32],
    z: &mut [f32],
) -> f64 {
    let nx = system.nx;
    // `precon` and `z` are zero outside the fluid, so non-fluid neighbours drop out.
    for &c in fluid_cells {
        let c = c as usize;
        let t = r[c] + precon[c - 1] * z[c - 1] + precon[c - nx] * z[c - nx];
        z[c] = t * precon[c];
    }
    let mut zr = 0.0f64;
    for &c in fluid_cells.iter().rev() {
        let c = c as usize;
        let v = (z[c] + precon[c] * (z[c + 1] + z[c + nx])) * precon[c];
        z[c] = v;
        zr += v as f64 * r[c] as f64;
    }
    zr
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 1D Poisson problem `−p'' = 1` on 5 unknowns with p = 0 beyond both ends, embedded in a
    /// 7×3 grid: its exact solution is `p_k = k(6 − k)/2`.
    #[test]
    fn pcg_solves_a_small_known_system_exactly() {
        let nx = 7;
        let n = nx * 3;
        let mut system = PressureSystem {
            nx,
            diag: vec![0.0; n],
            rhs: vec![0.0; n],
            ..Default::default()
        };
        let cells: Vec<u32> = (1..6).map(|i| (i + nx) as u32).collect();
        for &c in &cells {
            system.diag[c as usize] = 2.0;
            system.rhs[c as usize] = 1.0;
        }
        let mut p = vec![0.0; n];
        let types = vec![CellType::Fluid; n];
        let out = solve_pcg(
            &system,
            &mut PcgBuffers::default(),
            &mut p,
            &cells,
            GridShape {
                cell_type: &types,
                ny: 3,
            },
            PcgSettings {
                tolerance: 1e-6,
                max_iterations: 50,
                preconditioner: Preconditioner::Mic0,
            },
            &crate::sim::parallel::Serial,
        );
        for k in 1..6 {
            let exact = (k * (6 - k)) as f32 / 2.0;
            assert!(
                (p[k + nx] - exact).abs() < 1e-4,
                "p[{k}] = {} vs {exact}",
                p[k + nx]
            );
        }
        // A tridiagonal system: incomplete Cholesky is exact, so one iteration suffices.
        assert!(out.iterations <= 2, "took {} iterations", out.iterations);
        assert!(out.residual < 1e-6);
    }
}
