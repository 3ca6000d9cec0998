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
//! The vector loops run in [`CHUNKS`] runs of fluid cells (`pcg/chunks.rs`). The cells are in
//! index order, so each run writes a few contiguous pieces of each vector, and dot products
//! are summed per run and then in run order: the same result on any number of threads.

mod chunks;
mod mic;

use super::PressureSystem;
use super::multigrid::Multigrid;
use crate::sim::cpu::avx2_twins;
use crate::sim::lanes::{larger, max_in_lanes};
use crate::sim::parallel::{CHUNKS, Executor, Job, split_at_bounds, split_from};
use crate::sim::{CellType, Preconditioner};
use chunks::CellChunks;
use mic::{FaceShares, apply_preconditioner, build_preconditioner};

/// Fluid cells below which the vector loops stay on the calling thread (handing eight short
/// loops to the pool would cost more than they take).
const PARALLEL_FLUID: usize = 131_072;

/// The same for an executor whose batches start within a microsecond
/// ([`Executor::fine_grained`]): a vector update over this many cells takes about 5 µs.
const FINE_GRAINED_FLUID: usize = 8_192;

/// Adds `x · y` in f64 into four interleaved partial sums, element `k` into `lanes[k % 4]`.
#[inline(always)]
fn dot_lanes_body(x: &[f32], y: &[f32], lanes: &mut [f64; 4]) {
    let (xs, ys) = (x.chunks_exact(4), y.chunks_exact(4));
    let (xr, yr) = (xs.remainder(), ys.remainder());
    for (a, b) in xs.zip(ys) {
        for l in 0..4 {
            lanes[l] += a[l] as f64 * b[l] as f64;
        }
    }
    for (l, (a, b)) in xr.iter().zip(yr).enumerate() {
        lanes[l] += *a as f64 * *b as f64;
    }
}

/// The four partial sums of [`dot_lanes`], added.
fn sum_lanes(lanes: [f64; 4]) -> f64 {
    (lanes[0] + lanes[1]) + (lanes[2] + lanes[3])
}

/// `max|x|` over `x` (0 if empty), in eight lanes ([`crate::sim::lanes`]).
#[inline(always)]
fn max_abs_body(x: &[f32]) -> f32 {
    max_in_lanes(x, |a| a.abs())
}

/// `p += α·s` and `r −= α·z`, returning the new `max|r|` (taken in eight lanes, as
/// [`max_in_lanes`] does, in the same loop).
#[inline(always)]
fn step_solution_body(p: &mut [f32], r: &mut [f32], s: &[f32], z: &[f32], alpha: f32) -> f32 {
    for (p, s) in p.iter_mut().zip(s) {
        *p += alpha * s;
    }
    let n = r.len().min(z.len());
    let (r, z) = (&mut r[..n], &z[..n]);
    let mut lanes = [0.0f32; 8];
    let mut rs = r.chunks_exact_mut(8);
    let zs = z.chunks_exact(8);
    let z_rest = zs.remainder();
    for (r, z) in (&mut rs).zip(zs) {
        for l in 0..8 {
            r[l] -= alpha * z[l];
            lanes[l] = larger(lanes[l], r[l].abs());
        }
    }
    for (l, (r, z)) in rs.into_remainder().iter_mut().zip(z_rest).enumerate() {
        *r -= alpha * z;
        lanes[l] = larger(lanes[l], r.abs());
    }
    lanes.into_iter().fold(0.0, larger)
}

/// `s ← z + β·s`.
#[inline(always)]
fn step_search_body(s: &mut [f32], z: &[f32], beta: f32) {
    for (s, z) in s.iter_mut().zip(z) {
        *s = z + beta * *s;
    }
}

avx2_twins! {
    /// [`residual_dense_body`], eight wide where the CPU can.
    fn residual_dense / residual_dense_avx2 =
        residual_dense_body(system: &PressureSystem, p: &[f32], r: &mut [f32], lo: usize) -> f32;
    /// [`apply_dense_body`], eight wide where the CPU can.
    fn apply_dense / apply_dense_avx2 = apply_dense_body(
        system: &PressureSystem,
        s: &[f32],
        z: &mut [f32],
        lo: usize,
        lanes: &mut [f64; 4]
    );
    /// [`dot_lanes_body`], eight wide where the CPU can.
    fn dot_lanes / dot_lanes_avx2 = dot_lanes_body(x: &[f32], y: &[f32], lanes: &mut [f64; 4]);
    /// [`max_abs_body`], eight wide where the CPU can.
    fn max_abs / max_abs_avx2 = max_abs_body(x: &[f32]) -> f32;
    /// [`step_solution_body`], eight wide where the CPU can.
    fn step_solution / step_solution_avx2 =
        step_solution_body(p: &mut [f32], r: &mut [f32], s: &[f32], z: &[f32], alpha: f32) -> f32;
    /// [`step_search_body`], eight wide where the CPU can.
    fn step_search / step_search_avx2 = step_search_body(s: &mut [f32], z: &[f32], beta: f32);
}

/// Scratch vectors of the solve, reused between steps.
#[derive(Clone, Debug, Default)]
pub struct PcgBuffers {
    precon: Vec<f32>,
    residual: Vec<f32>,
    aux: Vec<f32>,
    search: Vec<f32>,
    multigrid: Multigrid,
    /// MIC(0)'s view of the cut operator, where obstacles cut faces.
    shares: FaceShares,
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
    // The residual is zero outside the runs' pieces: its first write zeroes the rest of each
    // run's range around its pieces, in the same jobs. With the multigrid
    // preconditioner, `z` is written whole by the first V-cycle and `s` copied whole from it
    // before either is read, and MIC(0)'s factor is not used: clearing those three (a megabyte
    // a projection at res 200, mostly out of cache) would be wasted.
    let mic = preconditioner == Preconditioner::Mic0;
    for (v, clear) in [
        (&mut buffers.residual, false),
        (&mut buffers.precon, mic),
        (&mut buffers.aux, mic),
        (&mut buffers.search, mic),
    ] {
        if clear || v.len() != n {
            v.clear();
            v.resize(n, 0.0);
        }
    }
    let parallel = fluid_cells.len() >= split_from(exec, PARALLEL_FLUID, FINE_GRAINED_FLUID);
    let chunks = CellChunks::new(fluid_cells, n, parallel);
    let b_max = chunks
        .all_pieces()
        .iter()
        .map(|&(lo, hi)| max_abs(&system.rhs[lo..hi]))
        .fold(0.0, larger);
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
        shares,
    } = buffers;

    // r ← b − A·p, fused with max|r|.
    let p = &*pressure;
    let maxima = chunks.map_pieces(exec, r, true, 0.0f32, |r, lo, max| {
        *max = larger(*max, residual_dense(system, p, r, lo));
    });
    let mut r_max = maxima.iter().copied().fold(0.0, larger);
    if r_max <= goal {
        return PcgOutcome {
            iterations: 0,
            residual: r_max / b_max,
        };
    }
    match preconditioner {
        Preconditioner::Mic0 => {
            // Where obstacles cut faces, both preconditioners are built on the cut operator.
            shares.fill(system);
            build_preconditioner(system, shares, fluid_cells, precon)
        }
        Preconditioner::Multigrid => {
            multigrid.build_on(system, shape.cell_type, fluid_cells, shape.ny, exec)
        }
    }
    let precon = &*precon;
    // z ← M⁻¹·r, returning z·r. MIC(0) writes `z` into `aux`; the V-cycle leaves it in the
    // multigrid's finest level, read from there (`M⁻¹·r` is not copied out, nor `r` in).
    let shares = &*shares;
    let precondition =
        |r: &mut Vec<f32>, aux: &mut [f32], multigrid: &mut Multigrid| match preconditioner {
            Preconditioner::Mic0 => {
                apply_preconditioner(system, shares, fluid_cells, precon, r, aux)
            }
            Preconditioner::Multigrid => {
                multigrid.apply_in_place(r, exec);
                chunks.dot(exec, multigrid.solution(), r)
            }
        };
    let mut sigma = precondition(r, z, multigrid);
    // Both are zero outside the fluid.
    chunks.copy(exec, s, z_of(preconditioner, z, multigrid));
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        // z ← A·s, fused with s·z.
        let search = &*s;
        let parts = chunks.map_pieces(exec, z, false, [0.0f64; 4], |z, lo, lanes| {
            apply_dense(system, search, z, lo, lanes)
        });
        let sz: f64 = parts.into_iter().map(sum_lanes).sum();
        if sz <= 0.0 {
            break;
        }
        let alpha = (sigma / sz) as f32;
        // p += α·s and r −= α·(A·s), fused with max|r|.
        let mut maxima = [0.0f32; CHUNKS];
        {
            let (s, z) = (&*s, &*z);
            let chunks = &chunks;
            let jobs: Vec<Job> = split_at_bounds(pressure, &chunks.grid)
                .into_iter()
                .zip(split_at_bounds(r, &chunks.grid))
                .zip(maxima.iter_mut())
                .enumerate()
                .map(|(k, ((p, r), max))| {
                    Box::new(move || {
                        let at = chunks.grid[k];
                        for &(lo, hi) in chunks.pieces_of(k) {
                            let (p, r) = (&mut p[lo - at..hi - at], &mut r[lo - at..hi - at]);
                            let m = step_solution(p, r, &s[lo..hi], &z[lo..hi], alpha);
                            *max = larger(*max, m);
                        }
                    }) as Job
                })
                .collect();
            chunks.run(exec, jobs);
        }
        r_max = maxima.iter().copied().fold(0.0, larger);
        if r_max <= goal {
            break;
        }
        let sigma_new = precondition(r, z, multigrid);
        let beta = (sigma_new / sigma) as f32;
        let z = z_of(preconditioner, z, multigrid);
        chunks.map_pieces(exec, s, false, (), |s, lo, _| {
            step_search(s, &z[lo..], beta)
        });
        sigma = sigma_new;
    }
    PcgOutcome {
        iterations,
        residual: r_max / b_max,
    }
}

/// Where [`solve_pcg`]'s preconditioner leaves `M⁻¹·r`: in `aux` (MIC(0)) or in the
/// multigrid.
fn z_of<'a>(preconditioner: Preconditioner, aux: &'a [f32], multigrid: &'a Multigrid) -> &'a [f32] {
    match preconditioner {
        Preconditioner::Mic0 => aux,
        Preconditioner::Multigrid => multigrid.solution(),
    }
}

/// `r ← b − A·p` over the stretch starting at grid index `lo` (zero where the diagonal is),
/// returning `max|r|`: the arithmetic of `b − `[`PressureSystem::apply`], in its order.
#[inline(always)]
fn residual_dense_body(system: &PressureSystem, p: &[f32], r: &mut [f32], lo: usize) -> f32 {
    let (n, nx) = (r.len(), system.nx);
    if n == 0 {
        return 0.0;
    }
    let hi = lo + n;
    let (diag, b, centre) = (&system.diag[lo..hi], &system.rhs[lo..hi], &p[lo..hi]);
    let (left, right) = (&p[lo - 1..hi - 1], &p[lo + 1..hi + 1]);
    let (down, up) = (&p[lo - nx..hi - nx], &p[lo + nx..hi + nx]);
    for k in 0..n {
        let q = b[k] - (diag[k] * centre[k] - (left[k] + right[k] + down[k] + up[k]));
        r[k] = if diag[k] != 0.0 { q } else { 0.0 };
    }
    for row in system.cut.rows_in(lo, hi) {
        let c = row.cell as usize;
        r[c - lo] = system.rhs[c] - row.apply(p, nx);
    }
    max_abs_body(r)
}

/// `z ← A·s` over the stretch starting at grid index `lo` (zero where the diagonal is), adding
/// `s · z` into `lanes` ([`dot_lanes_body`]). Written over shifted slices so that it
/// vectorises; the arithmetic is [`PressureSystem::apply`]'s, in its order.
#[inline(always)]
fn apply_dense_body(
    system: &PressureSystem,
    s: &[f32],
    z: &mut [f32],
    lo: usize,
    lanes: &mut [f64; 4],
) {
    let (n, nx) = (z.len(), system.nx);
    if n == 0 {
        return;
    }
    let hi = lo + n;
    let (diag, centre) = (&system.diag[lo..hi], &s[lo..hi]);
    let (left, right) = (&s[lo - 1..hi - 1], &s[lo + 1..hi + 1]);
    let (down, up) = (&s[lo - nx..hi - nx], &s[lo + nx..hi + nx]);
    for k in 0..n {
        let q = diag[k] * centre[k] - (left[k] + right[k] + down[k] + up[k]);
        z[k] = if diag[k] != 0.0 { q } else { 0.0 };
    }
    for row in system.cut.rows_in(lo, hi) {
        z[row.cell as usize - lo] = row.apply(s, nx);
    }
    dot_lanes_body(centre, z, lanes)
}

#[cfg(test)]
mod tests;
