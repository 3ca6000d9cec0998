//! Pressure projection: make the grid velocity divergence-free in the fluid cells.
//!
//! Chorin's projection on the MAC grid as in Bridson, *Fluid Simulation for Computer Graphics*
//! (ch. 5): for every fluid cell, `Σ_non-solid (p_c − p_n) = target_c − div_c`, with `p = 0` in air
//! (the free surface) and no flow through solid faces, which carry the solid's velocity. The
//! unknown is the pressure scaled by `dt / (ρ·h)`, so the update is simply
//! `u_face −= p_right − p_left`. [`project`] builds this system ([`PressureSystem`]) and hands it to
//! a linear solver, [`sor::solve_sor`] or [`pcg::solve_pcg`]; the system knows nothing of either.
//!
//! `target_c` is zero unless drift compensation is on: then a cell holding more particles than
//! the rest density (beyond a small dead band) is given a small outflow,
//! `k·(ρ/ρ₀ − 1 − band)·h/dt`, that undoes the compression over about one step (Müller, Ten
//! Minute Physics #18).
//!
//! Only fluid cells are visited ([`MacGrid::fluid_cells`]): air and solid cells cost nothing.

mod assembly;
mod gradient;
pub mod multigrid;
pub mod pcg;
pub mod sor;

use super::parallel::{CHUNKS, Executor, Job, chunk_bounds, split_at_bounds, split_from};
use super::{CellType, FluidParams, MacGrid, PressureSolver};

/// The Poisson system of one projection, stored per cell (zero outside the fluid).
#[derive(Clone, Debug, Default)]
pub struct PressureSystem {
    /// Cells across, for the vertical neighbours.
    pub nx: usize,
    /// Diagonal: number of non-solid neighbours of each fluid cell (zero elsewhere).
    pub diag: Vec<f32>,
    /// `1 / diag` (zero where `diag` is zero).
    pub inv_diag: Vec<f32>,
    /// Fluid cells with `(i + j)` even and a non-zero diagonal, in row order.
    pub red: Vec<u32>,
    /// Fluid cells with `(i + j)` odd and a non-zero diagonal, in row order.
    pub black: Vec<u32>,
    /// Right-hand side `target − div` in face-velocity units.
    pub rhs: Vec<f32>,
    /// The operator where obstacles cut faces; inactive while none do.
    pub cut: CutOperator,
}

/// The Poisson operator of a projection whose obstacles cut faces ([`crate::sim::cut_faces`]):
/// each face's coefficient is its open share, so row `c` reads
/// `diag_c·x_c − Σ open_f·x_n`.
///
/// CG's products and residuals, SOR's sweeps, MIC(0)'s factor and the multigrid's finest level
/// use this operator; the multigrid's coarse levels keep the voxelised one in
/// [`PressureSystem::diag`] (unit coefficients between the same cells). A preconditioner need
/// only approximate `A⁻¹` and be symmetric positive definite, so CG converges to the cut
/// system's solution either way; where the two operators differ it costs iterations, not
/// accuracy.
#[derive(Clone, Debug, Default)]
pub struct CutOperator {
    /// The rows obstacles cut: every cell of the obstacles' boxes that has an equation, in index
    /// order (none while no obstacle cuts faces). Everywhere else each face is whole and the row is the voxelised one to the bit
    /// (open shares of 1 change no sum), so a kernel runs the voxelised stencil and then redoes
    /// these few hundred rows.
    pub rows: Vec<CutRow>,
}

/// One row of the [`CutOperator`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CutRow {
    /// Its cell.
    pub cell: u32,
    /// The open shares of the cell's left, right, lower and upper faces
    /// ([`crate::sim::CutFaces::open_u`], [`crate::sim::CutFaces::open_v`]).
    pub open: [f32; 4],
    /// Sum of the cell's face coefficients, ghost weights included.
    pub diag: f32,
    /// `1 / diag`.
    pub inv_diag: f32,
}

impl CutRow {
    /// `Σ open_f·x_n` over the four neighbours, `x` read through `x(n)` (zero outside the
    /// fluid): the row's off-diagonal part, negated.
    #[inline]
    pub fn neighbour_sum_by(&self, x: impl Fn(usize) -> f32, nx: usize) -> f32 {
        let (c, [l, r, d, u]) = (self.cell as usize, self.open);
        l * x(c - 1) + r * x(c + 1) + d * x(c - nx) + u * x(c + nx)
    }

    /// [`Self::neighbour_sum_by`] over a slice.
    #[inline]
    pub fn neighbour_sum(&self, x: &[f32], nx: usize) -> f32 {
        self.neighbour_sum_by(|n| x[n], nx)
    }

    /// `(A·x)` at the row's cell.
    #[inline]
    pub fn apply(&self, x: &[f32], nx: usize) -> f32 {
        self.diag * x[self.cell as usize] - self.neighbour_sum(x, nx)
    }
}

impl CutOperator {
    /// The row of cell `c`, where obstacles cut it.
    pub fn row(&self, c: usize) -> Option<&CutRow> {
        let k = self
            .rows
            .binary_search_by_key(&c, |r| r.cell as usize)
            .ok()?;
        Some(&self.rows[k])
    }

    /// The rows of the cells `lo..hi`.
    #[inline]
    pub fn rows_in(&self, lo: usize, hi: usize) -> &[CutRow] {
        let rows = &self.rows[..];
        let from = rows.partition_point(|r| (r.cell as usize) < lo);
        let to = rows.partition_point(|r| (r.cell as usize) < hi);
        &rows[from..to.max(from)]
    }
}

/// The rows of a [`CutOperator`] walked beside cells visited in index order: [`RowWalk::at`]
/// finds a cell's row in amortised constant time, where [`CutOperator::row`] searches.
pub struct RowWalk<'a>(std::iter::Peekable<std::slice::Iter<'a, CutRow>>);

impl<'a> RowWalk<'a> {
    /// A walk over `rows` (in index order) from the start.
    pub fn new(rows: &'a [CutRow]) -> Self {
        Self(rows.iter().peekable())
    }

    /// The row of cell `c`, if obstacles cut it; `c` must not be below the last call's.
    #[inline]
    pub fn at(&mut self, c: usize) -> Option<&'a CutRow> {
        while self.0.next_if(|r| (r.cell as usize) < c).is_some() {}
        self.0.peek().copied().filter(|r| r.cell as usize == c)
    }
}

impl PressureSystem {
    /// Sum of the four neighbours of `c` in `x`; `x` must be zero outside the fluid, which makes
    /// this exactly the off-diagonal part of the row.
    #[inline]
    pub fn neighbour_sum(&self, x: &[f32], c: usize) -> f32 {
        x[c - 1] + x[c + 1] + x[c - self.nx] + x[c + self.nx]
    }

    /// `(A·x)_c`, the cut row where obstacles cut faces (found by a search: the kernels walk
    /// [`CutOperator::rows`] instead).
    #[inline]
    pub fn apply(&self, x: &[f32], c: usize) -> f32 {
        if let Some(row) = self.cut.row(c) {
            return row.apply(x, self.nx);
        }
        self.diag[c] * x[c] - self.neighbour_sum(x, c)
    }

    /// Largest `|b − A·x|` over the fluid cells.
    pub fn residual_max(&self, x: &[f32], fluid_cells: &[u32]) -> f32 {
        fluid_cells
            .iter()
            .map(|&c| (self.rhs[c as usize] - self.apply(x, c as usize)).abs())
            .fold(0.0, f32::max)
    }
}

/// Scratch buffers of the projection, kept between steps so a step allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct PressureWorkspace {
    /// The system being solved.
    pub system: PressureSystem,
    /// PCG buffers.
    pub pcg: pcg::PcgBuffers,
}

/// What one projection did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ProjectionStats {
    /// Solver iterations (sweeps for SOR).
    pub iterations: u32,
    /// Final residual relative to the right-hand side, max norm.
    pub residual: f32,
    /// Largest remaining divergence error `|div − target|` in a fluid cell, 1/s.
    pub div_max: f32,
    /// RMS of the remaining divergence error over the fluid cells, 1/s.
    pub div_rms: f32,
}

/// Compression that drift compensation leaves alone, as a fraction of the rest density.
///
/// Hexagonal packing splatted onto the grid already reads up to 3.8% above the rest density in
/// some cells (the lattice aliases against the cells); correcting that would set still water in
/// motion at about `0.04·h/dt`. Real drift clumps particles by tens of percent.
pub const DRIFT_DEAD_BAND: f32 = 0.05;

/// Divergence target of cell `c` for drift compensation, in face-velocity units.
#[inline]
fn drift_target(grid: &MacGrid, c: usize, stiffness_h_over_dt: f32) -> f32 {
    if stiffness_h_over_dt == 0.0 {
        return 0.0;
    }
    drift_for(grid.density[c] / grid.rest_density, stiffness_h_over_dt)
}

/// [`drift_target`] of a cell at `relative_density` (its density over the rest density), for a
/// non-zero stiffness.
#[inline(always)]
fn drift_for(relative_density: f32, stiffness_h_over_dt: f32) -> f32 {
    let excess = relative_density - 1.0 - DRIFT_DEAD_BAND;
    if excess > 0.0 {
        stiffness_h_over_dt * excess
    } else {
        0.0
    }
}

/// Projects the grid velocity onto its divergence-free part (plus the drift target) over `dt`.
///
/// The divergence left behind (`div_max`, `div_rms`) costs a pass over the fluid as long as the
/// assembly's; it is measured only when `measure` asks (the diagnostics read it once a step,
/// after the last sub-step) and is zero otherwise.
pub fn project(
    grid: &mut MacGrid,
    workspace: &mut PressureWorkspace,
    params: &FluidParams,
    dt: f32,
    measure: bool,
    exec: &impl Executor,
) -> ProjectionStats {
    let n = grid.len();
    let nx = grid.nx;
    let system = &mut workspace.system;
    system.nx = nx;
    // Zero outside the fluid (the solvers sweep whole stretches of cells and rely on it): each
    // piece below clears its own stretch.
    for v in [&mut system.diag, &mut system.inv_diag, &mut system.rhs] {
        v.resize(n, 0.0);
    }
    system.red.clear();
    system.black.clear();
    let drift = if params.drift_compensation && grid.rest_density > 0.0 && dt > 0.0 {
        params.drift_stiffness * grid.cell_size / dt
    } else {
        0.0
    };
    let sub_cell = params.sub_cell_surface;
    let fields = assembly::Fields {
        types: &grid.cell_type,
        density: &grid.density,
        u: &grid.u,
        v: &grid.v,
        nx,
        rest_density: grid.rest_density,
        drift,
    };
    let cells = &grid.fluid_cells[..];
    let fields = &fields;
    let pressure = &mut grid.pressure;
    assemble_in_pieces(system, fields, cells, pressure, sub_cell, exec);
    if grid.cut.active() {
        assembly::assemble_cut_rows(system, fields, &grid.cut, sub_cell, pressure);
    } else {
        system.cut.rows.clear();
    }
    // The colour lists serve only SOR's red-black sweeps.
    if params.solver == PressureSolver::Sor {
        for &c in &grid.fluid_cells {
            if system.diag[c as usize] == 0.0 {
                continue;
            }
            let c = c as usize;
            if (c % nx + c / nx).is_multiple_of(2) {
                system.red.push(c as u32)
            } else {
                system.black.push(c as u32)
            }
        }
    }

    let (iterations, residual) = match params.solver {
        PressureSolver::Sor => {
            sor::solve_sor(
                system,
                &mut grid.pressure,
                params.sor_iterations,
                params.over_relaxation,
            );
            let b = grid
                .fluid_cells
                .iter()
                .map(|&c| system.rhs[c as usize].abs())
                .fold(0.0, f32::max);
            let r = system.residual_max(&grid.pressure, &grid.fluid_cells);
            (params.sor_iterations, if b > 0.0 { r / b } else { 0.0 })
        }
        PressureSolver::Pcg => {
            let out = pcg::solve_pcg(
                system,
                &mut workspace.pcg,
                &mut grid.pressure,
                &grid.fluid_cells,
                pcg::GridShape {
                    cell_type: &grid.cell_type,
                    ny: grid.ny,
                },
                pcg::PcgSettings {
                    tolerance: params.tolerance,
                    max_iterations: params.max_iterations,
                    preconditioner: params.preconditioner,
                },
                exec,
            );
            (out.iterations, out.residual)
        }
    };
    gradient::apply_pressure_gradient(grid, sub_cell, exec);
    if grid.cut.active() {
        gradient::close_cut_faces(grid);
    }

    // The divergence error left behind, in 1/s: per run of fluid cells on `exec` (the largest
    // error and the sum of squares, the sums added in run order).
    let (max, sum2) = if measure {
        let (grid, diag, rows) = (&*grid, &system.diag[..], &system.cut.rows[..]);
        let cells = &grid.fluid_cells[..];
        let bounds = chunk_bounds(cells.len());
        let mut parts = [(0.0f32, 0.0f64); CHUNKS];
        let jobs: Vec<Job> = parts
            .iter_mut()
            .zip(bounds.windows(2))
            .map(|(part, w)| {
                let run = &cells[w[0]..w[1]];
                Box::new(move || *part = divergence_error(grid, diag, run, rows, drift)) as Job
            })
            .collect();
        if cells.len() >= split_from(exec, usize::MAX, ASSEMBLY_PARALLEL_FLUID) {
            exec.run(jobs);
        } else {
            jobs.into_iter().for_each(|job| job());
        }
        parts
            .iter()
            .fold((0.0f32, 0.0f64), |(m, s), &(pm, ps)| (m.max(pm), s + ps))
    } else {
        (0.0, 0.0)
    };
    let count = grid.fluid_cells.len().max(1) as f64;
    ProjectionStats {
        iterations,
        residual,
        div_max: max,
        div_rms: (sum2 / count).sqrt() as f32,
    }
}

/// The assembly in pieces of the grid that each hold a share of the fluid cells `cells`, each
/// cleared, warm-started and assembled as its own job.
fn assemble_in_pieces(
    system: &mut PressureSystem,
    fields: &assembly::Fields,
    cells: &[u32],
    pressure: &mut [f32],
    sub_cell: bool,
    exec: &impl Executor,
) {
    let n = pressure.len();
    // The grid in pieces that each hold a share of the fluid cells: piece `k` runs from its
    // first fluid cell to the next piece's (the first from cell 0, the last to the end).
    let m = cells.len();
    let pieces = if m < split_from(exec, usize::MAX, ASSEMBLY_PARALLEL_FLUID) {
        1
    } else {
        CHUNKS
    };
    // Piece `k`'s fluid cells are `cells[share(k)..share(k + 1)]`.
    let share = |k: usize| k * m / pieces;
    let mut bounds = [n; CHUNKS + 1];
    bounds[0] = 0;
    for (k, b) in bounds.iter_mut().enumerate().take(pieces).skip(1) {
        *b = cells[share(k)] as usize;
    }
    let bounds = &bounds[..=pieces];
    let share = &share;
    let jobs: Vec<Job> = split_at_bounds(&mut system.diag, bounds)
        .into_iter()
        .zip(split_at_bounds(&mut system.inv_diag, bounds))
        .zip(split_at_bounds(&mut system.rhs, bounds))
        .zip(split_at_bounds(pressure, bounds))
        .enumerate()
        .map(|(k, (((diag, inv_diag), rhs), pressure))| {
            let base = bounds[k];
            let mine = &cells[share(k)..share(k + 1)];
            Box::new(move || {
                for v in [&mut *diag, &mut *inv_diag, &mut *rhs] {
                    v.fill(0.0);
                }
                // Pressure is zero outside the fluid; inside it keeps last step's value as a
                // warm start. A select on every cell, so that the loop runs in vector registers.
                let types = &fields.types[base..base + pressure.len()];
                for (p, &t) in pressure.iter_mut().zip(types) {
                    *p = if t == CellType::Fluid { *p } else { 0.0 };
                }
                let rows = assembly::Rows {
                    diag: &mut *diag,
                    inv_diag,
                    rhs,
                    base,
                };
                assembly::assemble_into(rows, fields, mine, sub_cell);
                // Walled in on every side: no equation, and no pressure.
                for &c in mine {
                    let c = c as usize - base;
                    if diag[c] == 0.0 {
                        pressure[c] = 0.0;
                    }
                }
            }) as Job
        })
        .collect();
    exec.run(jobs);
}

/// The largest divergence error left at the fluid cells `cells` that have an equation, in 1/s,
/// and the sum of their squares.
/// The largest divergence error over `cells` and the sum of its squares, in 1/s; `rows` are
/// the cut rows in index order (the cut divergence is needed only there).
fn divergence_error(
    grid: &MacGrid,
    diag: &[f32],
    cells: &[u32],
    rows: &[CutRow],
    drift: f32,
) -> (f32, f64) {
    let (mut max, mut sum2) = (0.0f32, 0.0f64);
    let mut add = |c: usize, divergence: f32| {
        let err = (divergence - drift_target(grid, c, drift)).abs() * grid.inv_cell_size;
        max = max.max(err);
        sum2 += (err as f64).powi(2);
    };
    let equations = cells
        .iter()
        .map(|&c| c as usize)
        .filter(|&c| diag[c] != 0.0);
    if rows.is_empty() {
        equations.for_each(|c| add(c, grid.whole_face_divergence(c)));
    } else {
        let mut rows = RowWalk::new(rows);
        for c in equations {
            if rows.at(c).is_some() {
                add(c, grid.cut.divergence(&grid.u, &grid.v, grid.nx, c));
            } else {
                add(c, grid.whole_face_divergence(c));
            }
        }
    }
    (max, sum2)
}

/// Smallest share of a cell the free surface may sit from a fluid cell's centre: closer, and the
/// ghost pressure's weight `1/θ` would make the system stiff for no visible gain.
pub const MIN_SURFACE_FRACTION: f32 = 0.1;

/// Where the free surface crosses the segment from fluid cell `c` to its air neighbour `n`, as a
/// fraction `θ` of the cell size from `c`'s centre: where the splatted particle density,
/// interpolated linearly between the two centres, falls to half the density of the water
/// beside it ([`surface_reference`]; a flat surface through a cell centre gives that centre
/// exactly half). `p = 0` is imposed there through a ghost pressure `p_n = p_c·(θ − 1)/θ`
/// (Gibou, Fedkiw, Cheng & Kang 2002; Enright, Nguyen, Gibou & Fedkiw 2003), instead of at the
/// air cell's centre (θ = 1), which puts the surface up to one cell too high.
#[inline]
pub fn surface_fraction(grid: &MacGrid, c: usize, n: usize) -> f32 {
    if grid.rest_density <= 0.0 {
        return 1.0;
    }
    surface_fraction_in(&grid.cell_type, &grid.density, grid.rest_density, c, n)
}

/// [`surface_fraction`] from the cell types and densities, with a positive rest density.
#[inline(always)]
fn surface_fraction_in(types: &[CellType], density: &[f32], rest: f32, c: usize, n: usize) -> f32 {
    // The cell on the far side of `c` from `n`; fluid cells lie inside the solid ring, so it
    // is on the grid.
    let o = 2 * c - n;
    let reference = surface_reference(types[o], density[o], rest);
    surface_fraction_of(density[c], density[n], reference)
}

/// Smallest and largest [`surface_reference`], as shares of the rest density.
pub const SURFACE_REFERENCE_RANGE: (f32, f32) = (0.5, 1.25);

/// The density of full water that the surface between a fluid cell and its air neighbour is
/// half of: that of the cell on the fluid cell's far side where it is fluid (clamped into
/// [`SURFACE_REFERENCE_RANGE`] of `rest`), else the rest density.
///
/// The splat reads low beside a wall: part of each centre's kernel lies inside the wall, and
/// particles keep a radius from it, so a cell of full water by a wall holds 65–80% of the rest
/// density. Measured against the rest density such a cell looked half empty and put the surface
/// up to half a cell low in the columns by the walls, where it then jumped from step to step
/// and shook the water (at res 100 the top row by a wall moved at 2.3e-2 m/s, twenty times the
/// rest of the tank). The cell beside it on the same line holds water packed the same way, so
/// the ratio places the surface level with the open water's. The clamp keeps a splash's sparse
/// or a clump's compressed cell from moving the surface far.
#[inline(always)]
pub fn surface_reference(far_type: CellType, far_density: f32, rest: f32) -> f32 {
    if far_type == CellType::Fluid {
        let (lo, hi) = SURFACE_REFERENCE_RANGE;
        far_density.clamp(lo * rest, hi * rest)
    } else {
        rest
    }
}

/// [`surface_fraction`] from a fluid cell of density `fluid_density` to an air cell of density
/// `air_density`, the surface lying where the density falls to half of `reference` (positive).
#[inline(always)]
fn surface_fraction_of(fluid_density: f32, air_density: f32, reference: f32) -> f32 {
    let (fa, fb) = (fluid_density / reference, air_density / reference);
    let theta = if fa > fb { (fa - 0.5) / (fa - fb) } else { 1.0 };
    theta.clamp(MIN_SURFACE_FRACTION, 1.0)
}

/// Fluid cells from which the assembly (and the clearing before it) is cut into pieces for an
/// executor whose batches start within a microsecond; a task pool never gets it (about 0.1 ms
/// a projection at res 200 on one core).
const ASSEMBLY_PARALLEL_FLUID: usize = 8_192;

#[cfg(test)]
mod tests;
