//! The FLIP step as a recipe of named stages, each a public function.
//!
//! The order is the seed thesis's and Müller's Ten Minute Physics #18 — integrate, separate
//! particles, collide, particles → grid, density, project, grid → particles — with one addition
//! in front of separation: [`sort`] reorders the particles into hash-cell order so that every later
//! stage walks memory in order and can be cut into parallel chunks. Each stage takes the
//! [`FluidState`] it needs, plain particle slices and an [`Executor`], so the sandbox can run every
//! stage as its own ECS system on component slices and Bevy's task pool, while
//! [`Simulation`](super::Simulation) runs the same functions in the same order for headless use.
//! Results never depend on the executor.

mod plan;

pub use plan::{
    PARALLEL_PLAN_PARTICLES, SEPARATION_PERIOD, Substep, SubstepClock, plan_substeps,
    separation_passes, sorts_in_substep,
};

use super::cpu::avx2_twins;
use super::parallel::{Executor, map_chunks2};
use super::transfer::SplatBuffers;
use super::{
    Advection, FluidParams, MacGrid, Obstacle, ParticleHash, PressureWorkspace, ProjectionStats,
    Tank, Walls, advection, bodies, boundary, density, particle_hash, pressure, separation,
    transfer,
};
use glam::{Mat2, Vec2};

/// Density of water, kg/m³ (for energies).
pub const WATER_DENSITY: f32 = 1000.0;

/// The grid and the scratch the stages reuse between steps: everything but the particles and
/// obstacles.
#[derive(Clone, Debug)]
pub struct FluidState {
    /// The MAC grid.
    pub grid: MacGrid,
    /// The user's walls (solid cells besides the border).
    pub walls: Walls,
    /// Neighbour search and particle order.
    pub hash: ParticleHash,
    /// Pressure-solve buffers.
    pub pressure: PressureWorkspace,
    /// Per-chunk splat accumulators.
    pub splat: SplatBuffers,
    /// Particle radius, m.
    pub particle_radius: f32,
    /// Where particle centres may be.
    pub tank: Tank,
    /// The last projection's figures.
    pub last_projection: ProjectionStats,
    /// Positions at the start of the sub-step, kept while the grid solve is off or the user has
    /// built walls (whose continuous collision needs the true path, separation's pushes
    /// included).
    pub start_positions: Vec<Vec2>,
    /// Whether the APIC matrices were sorted along with the particles last sub-step.
    pub affine_in_order: bool,
}

impl FluidState {
    /// A state for a grid of `cells` of `cell_size` holding particles of `particle_radius`.
    pub fn new(cells: (usize, usize), cell_size: f32, particle_radius: f32) -> Self {
        let mut grid = MacGrid::new(cells.0, cells.1, cell_size);
        grid.rest_density = density::rest_density(cell_size, particle_radius);
        let tank = Tank::of_grid(&grid, particle_radius);
        let size = Vec2::new(cells.0 as f32, cells.1 as f32) * cell_size;
        Self {
            hash: ParticleHash::new(size, 2.2 * particle_radius),
            walls: Walls::new(cells.0, cells.1, cell_size),
            grid,
            pressure: PressureWorkspace::default(),
            splat: SplatBuffers::default(),
            particle_radius,
            tank,
            last_projection: ProjectionStats::default(),
            start_positions: Vec::new(),
            affine_in_order: true,
        }
    }

    /// Mass of one particle per metre of depth, kg/m: the area it fills at rest density.
    pub fn particle_mass(&self) -> f32 {
        WATER_DENSITY * self.particle_area()
    }

    /// Area one particle fills at rest density, m².
    pub fn particle_area(&self) -> f32 {
        2.0 * 3f32.sqrt() * self.particle_radius * self.particle_radius
    }
}

/// Stage 1: advection with the last projected velocity, then gravity; obstacles and bodies move
/// by their velocity ([`bodies::advance`]).
///
/// [`FluidParams::advection`] picks the rule ([`advection`]): forward Euler with each
/// particle's own velocity, or the midpoint rule through the grid velocity the last gather
/// packed (Euler for the first sub-step after a load without a saved flow or a switch of the
/// grid solve).
///
/// Advecting *before* adding gravity matters: the velocity a particle holds here came out of the
/// last projection and is divergence-free, whereas `v + g·dt` is not. Müller's #18 demo adds
/// gravity first and so sinks every particle by `g·dt²` per step, which its particle separation and
/// drift compensation then fight (still water jitters at about `g·dt`, 0.16 m/s at 60 Hz). This is
/// Bridson's order: advect, body forces, project.
///
/// With the grid solve off, the start positions are kept so that [`collide`] can give particles
/// the velocity their corrected motion implies (position-based dynamics); otherwise separation
/// would hold them up while gravity grew their velocity without bound.
pub fn integrate(
    state: &mut FluidState,
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    obstacles: &mut [Obstacle],
    params: &FluidParams,
    dt: f32,
    exec: &impl Executor,
) {
    let dv = params.gravity * dt;
    state.start_positions.clear();
    if params.fluid_solve && state.walls.any() {
        state.start_positions.extend_from_slice(positions);
    }
    if params.fluid_solve {
        let faces = &state.splat;
        if params.advection == Advection::Midpoint && faces.has_packed_faces(&state.grid) {
            advection::advect_midpoint(
                &state.grid,
                faces,
                state.tank,
                positions,
                velocities,
                dt,
                dv,
                params.transfer,
                exec,
            );
        } else {
            advection::advect_euler(positions, velocities, dt, dv, exec);
        }
    } else {
        // No projection to stay consistent with: plain symplectic Euler. The gather does not
        // run either, so its packed faces would be stale when the solve comes back on.
        state.splat.clear_packed_faces();
        state.start_positions.extend_from_slice(positions);
        for (p, v) in positions.iter_mut().zip(velocities.iter_mut()) {
            *v += dv;
            *p += *v * dt;
        }
    }
    bodies::advance(obstacles, &state.grid, &state.walls, dt);
}

/// Stage 1½: reorder the particles into hash-cell order (and build the neighbour hash).
///
/// Particles are interchangeable, so permuting their data among the entities changes nothing
/// physical; it keeps neighbours together in memory for every later stage.
///
/// The APIC matrices travel along only while APIC is on (16 bytes a particle that PIC/FLIP never
/// reads); when APIC comes back on they are out of order, so they start again from zero (one
/// step of PIC for the rotation they carried).
pub fn sort(
    state: &mut FluidState,
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
    params: &FluidParams,
    exec: &impl Executor,
) {
    let apic = params.transfer == super::Transfer::Apic;
    if apic && !state.affine_in_order {
        affine.fill(Mat2::ZERO);
    }
    state.affine_in_order = apic;
    let affine = if apic { affine } else { &mut [] };
    particle_hash::sort_particles(
        &mut state.hash,
        positions,
        velocities,
        affine,
        &mut state.start_positions,
        exec,
    );
}

/// Stage 2: push overlapping particles apart, `passes` times (skipped when `collisions` is off;
/// see [`separation_passes`]). The hash must be fresh: [`sort`] ran in this sub-step.
pub fn separate(
    state: &mut FluidState,
    positions: &mut [Vec2],
    params: &FluidParams,
    passes: u32,
    exec: &impl Executor,
) {
    if params.collisions && passes > 0 {
        separation::separate_particles(
            &mut state.hash,
            positions,
            2.0 * state.particle_radius * params.separation_distance,
            passes,
            exec,
        );
    }
}

/// Stage 3: obstacles and walls on the particles, obstacles marked solid on the grid. Returns
/// what the correction had to repair, counted before it did ([`boundary::LeakCount`]).
pub fn collide(
    state: &mut FluidState,
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    obstacles: &[Obstacle],
    params: &FluidParams,
    dt: f32,
    exec: &impl Executor,
) -> boundary::LeakCount {
    let stop_at_walls = !params.fluid_solve;
    let (tank, radius) = (state.tank, state.particle_radius);
    let solids: &[Obstacle] = if params.collisions { obstacles } else { &[] };
    let reach = if params.collisions { radius } else { 0.0 };
    let start = &state.start_positions;
    let dv = if params.fluid_solve {
        params.gravity * dt
    } else {
        Vec2::ZERO
    };
    let counts = map_chunks2(exec, positions, velocities, |first, pos, vel| {
        let kept = start.get(first..first + pos.len()).unwrap_or(&[]);
        let motion = boundary::SubstepMotion {
            dt,
            dv,
            start: kept,
            escape: radius + tank.wall * (1.0 + params.max_cfl),
        };
        let count = boundary::collide_particles(
            pos,
            vel,
            motion,
            obstacles,
            solids,
            (&state.walls, params.collisions),
            tank,
            reach,
            stop_at_walls,
        );
        if !params.fluid_solve && !kept.is_empty() && dt > 0.0 {
            // Corrections may only take energy out: the implied velocity is capped at the speed
            // the particle had, or deep overlaps in a pile would be shot apart.
            for ((v, p), p0) in vel.iter_mut().zip(pos.iter()).zip(kept) {
                let implied = (*p - *p0) / dt;
                *v = implied.clamp_length_max(v.length());
            }
        }
        count
    });
    boundary::mark_solids(
        &mut state.grid,
        obstacles,
        &state.walls,
        params.cut_solid_faces && params.fluid_solve,
    );
    let mut total = boundary::LeakCount::default();
    for c in counts {
        total += c;
    }
    total
}

/// Whether a particle's position and velocity are both finite (the test every NaN check uses).
#[inline]
pub fn is_finite_particle(position: Vec2, velocity: Vec2) -> bool {
    position.is_finite() && velocity.is_finite()
}

/// Counts particles with a non-finite position or velocity, in parallel chunks. The caller
/// removes them ([`cull`] for plain vectors; the ECS despawns the entities).
///
/// It runs before the first sub-step and after every one, so it is a pass over the particles
/// as often as the step's stages. A chunk is first tested whole, branch-free and eight floats
/// at a time (`all_particles_finite`); only a chunk that holds a non-finite float is counted
/// particle by particle. The per-particle count alone took about 20 instructions a particle
/// (3.9% of the instructions of a res-200 tank's first 20 steps on one core, callgrind).
pub fn count_non_finite(
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    exec: &impl Executor,
) -> usize {
    map_chunks2(exec, positions, velocities, |_, p, v| {
        if all_particles_finite(p, v) {
            return 0;
        }
        p.iter()
            .zip(v.iter())
            .filter(|(p, v)| !is_finite_particle(**p, **v))
            .count()
    })
    .into_iter()
    .sum()
}

/// Whether every position and velocity is finite: [`is_finite_particle`] of every particle,
/// tested over the whole slices at once ([`all_finite`]).
fn all_particles_finite(positions: &[Vec2], velocities: &[Vec2]) -> bool {
    all_finite(floats(positions)) && all_finite(floats(velocities))
}

/// The coordinates of `v`, `x` then `y` for each vector.
fn floats(v: &[Vec2]) -> &[f32] {
    // SAFETY: `Vec2` is `#[repr(C)] { x: f32, y: f32 }` with no padding (glam documents its
    // layout), so `v.len()` of them are `2 · v.len()` consecutive, initialised `f32`s.
    unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<f32>(), 2 * v.len()) }
}

/// Bits of an `f32`'s exponent: all set for infinities and NaNs, and only for them.
const EXPONENT_BITS: u32 = 0x7f80_0000;

avx2_twins! {
    /// Whether every float of `xs` is finite (neither infinite nor NaN), eight wide where the
    /// CPU can.
    fn all_finite / all_finite_avx2 = all_finite_body(xs: &[f32]) -> bool;
}

/// [`all_finite`]'s loop: an OR over every float of whether its exponent bits are all set, with
/// no branch, so that the compiler keeps it in vector registers.
#[inline(always)]
fn all_finite_body(xs: &[f32]) -> bool {
    let mut bad = 0u32;
    for &x in xs {
        bad |= ((x.to_bits() & EXPONENT_BITS) == EXPONENT_BITS) as u32;
    }
    bad == 0
}

/// Removes every particle with a non-finite position or velocity from plain vectors, keeping
/// the order of the rest; returns how many went. A NaN is an error to report, not a state to
/// repair: left in, one NaN particle poisons the grid and with it every particle.
pub fn cull(
    positions: &mut Vec<Vec2>,
    velocities: &mut Vec<Vec2>,
    affine: &mut Vec<Mat2>,
) -> usize {
    let n = positions.len();
    if all_particles_finite(positions, velocities) {
        return 0;
    }
    let keep: Vec<bool> = positions
        .iter()
        .zip(velocities.iter())
        .map(|(p, v)| is_finite_particle(*p, *v))
        .collect();
    let mut it = keep.iter();
    positions.retain(|_| *it.next().unwrap_or(&true));
    let mut it = keep.iter();
    velocities.retain(|_| *it.next().unwrap_or(&true));
    if affine.len() == n {
        let mut it = keep.iter();
        affine.retain(|_| *it.next().unwrap_or(&true));
    }
    keep.iter().filter(|k| !**k).count()
}

/// Stage 4: particle velocities onto the grid, cell typing.
pub fn to_grid(
    state: &mut FluidState,
    positions: &[Vec2],
    velocities: &[Vec2],
    affine: &[Mat2],
    params: &FluidParams,
    exec: &impl Executor,
) {
    if params.fluid_solve {
        transfer::particles_to_grid(
            &mut state.grid,
            &mut state.splat,
            positions,
            velocities,
            affine,
            params.transfer,
            exec,
        );
    }
}

/// Stage 5: particle density on the cells (always: the diagnostics read it).
pub fn update_density(state: &mut FluidState, positions: &[Vec2], exec: &impl Executor) {
    let mut out = std::mem::take(&mut state.grid.density);
    transfer::splat_density(&state.grid, &mut state.splat, positions, &mut out, exec);
    state.grid.density = out;
}

/// Stage 6: pressure projection; `measure` asks for the divergence it leaves behind (see
/// [`pressure::project`]).
pub fn project(
    state: &mut FluidState,
    params: &FluidParams,
    dt: f32,
    measure: bool,
    exec: &impl Executor,
) -> ProjectionStats {
    let stats = if params.fluid_solve {
        pressure::project(
            &mut state.grid,
            &mut state.pressure,
            params,
            dt,
            measure,
            exec,
        )
    } else {
        ProjectionStats::default()
    };
    state.last_projection = stats;
    stats
}

/// Stage 6½: the projection's pressure and gravity on the free bodies ([`bodies::couple`]).
pub fn couple(state: &FluidState, obstacles: &mut [Obstacle], params: &FluidParams, dt: f32) {
    if params.fluid_solve {
        bodies::couple(&state.grid, obstacles, params.gravity, dt);
    } else {
        for o in obstacles.iter_mut().filter(|o| o.density().is_some()) {
            o.velocity += params.gravity * dt;
        }
    }
}

/// Stage 7: grid velocities back onto the particles.
pub fn to_particles(
    state: &mut FluidState,
    positions: &[Vec2],
    velocities: &mut [Vec2],
    affine: &mut [Mat2],
    params: &FluidParams,
    exec: &impl Executor,
) {
    if params.fluid_solve {
        transfer::grid_to_particles(
            &state.grid,
            &mut state.splat,
            positions,
            velocities,
            affine,
            params.transfer,
            params.flip_ratio,
            exec,
        );
    }
}

#[cfg(test)]
mod tests;
