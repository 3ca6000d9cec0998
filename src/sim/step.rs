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

use super::parallel::{Executor, chunk_bounds, map_chunks2, map_ranges};
use super::transfer::SplatBuffers;
use super::{
    Advection, FluidParams, MacGrid, Obstacle, ParticleHash, PressureWorkspace, ProjectionStats,
    Tank, Walls, advection, bodies, boundary, cfl, density, particle_hash, pressure, separation,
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

/// Sub-steps for a step of `dt`: as many as the CFL rule asks for the fastest particle or
/// obstacle (after gravity acts for `dt`), and as many as anything closing on an obstacle needs
/// ([`cfl::obstacle_substeps`]). The sandbox and [`Simulation`](super::Simulation) both plan
/// with this.
pub fn plan_substeps(
    state: &FluidState,
    positions: &[Vec2],
    velocities: &[Vec2],
    obstacles: &[Obstacle],
    params: &FluidParams,
    dt: f32,
    exec: &impl Executor,
) -> u32 {
    // Both passes take maxima only, so cutting the particles into parts gives the same bits.
    let n = velocities.len().min(positions.len());
    let fastest = plan_map(exec, n, |r| {
        velocities[r]
            .iter()
            .map(|v| v.length_squared())
            .fold(0.0f32, f32::max)
    })
    .into_iter()
    .fold(0.0f32, f32::max)
    .sqrt();
    // The obstacles' own speeds count for the CFL rule and start their closing speeds.
    let own = cfl::own_speeds(obstacles);
    let solids = own.iter().copied().fold(0.0f32, f32::max);
    let speed = fastest.max(solids) + params.gravity.length() * dt;
    let (h, max) = (state.grid.cell_size, params.max_substeps);
    // Separation and collisions may push a particle about a diameter off its straight path.
    let margin = 2.0 * state.particle_radius;
    let mut closing = own.clone();
    if !obstacles.is_empty() {
        let parts = plan_map(exec, n, |r| {
            let mut c = own.clone();
            let (p, v) = (&positions[r.clone()], &velocities[r]);
            cfl::closing_speeds(obstacles, p, v, fastest, dt, margin, &mut c);
            c
        });
        for part in parts {
            for (c, v) in closing.iter_mut().zip(part) {
                *c = c.max(v);
            }
        }
    }
    cfl::substeps(speed, dt, h, params.max_cfl, max)
        .max(cfl::substeps_for_closing(obstacles, &closing, dt, max))
}

/// Particles from which [`plan_substeps`] cuts its passes into parts for the executor.
pub const PARALLEL_PLAN_PARTICLES: usize = 16_384;

/// `f` over the particles `0..n`: in [`CHUNKS`](super::parallel::CHUNKS) parts on `exec` from
/// [`PARALLEL_PLAN_PARTICLES`], else in one.
fn plan_map<R: Send + Default>(
    exec: &impl Executor,
    n: usize,
    f: impl Fn(std::ops::Range<usize>) -> R + Sync,
) -> Vec<R> {
    if n >= PARALLEL_PLAN_PARTICLES {
        map_ranges(exec, &chunk_bounds(n), f)
    } else {
        vec![f(0..n)]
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

/// Simulated time that [`FluidParams::separation_iterations`] is counted over: Müller's #18
/// runs its passes once a 60 Hz frame.
pub const SEPARATION_PERIOD: f32 = 1.0 / 60.0;

/// Separation passes that the sub-step covering `from..to` seconds of its step runs.
///
/// [`FluidParams::separation_iterations`] is a rate: passes per [`SEPARATION_PERIOD`] of
/// simulated time, not per sub-step. Clumping grows with simulated time, so a step that the CFL
/// rule cuts in three needs no more separation than one, and a 1/10 s step needs six times the
/// passes of a 1/60 s one. The passes owed by time `t` are `⌈iterations · t / period⌉` (at
/// least one once any time has passed); each sub-step runs what came due in it, so 2 passes
/// over a step in three sub-steps run as 1, 1, 0. Running the full count every sub-step made
/// separation the largest stage at res 200, where the tank needs about 2.6 sub-steps a step.
pub fn separation_passes(iterations: u32, from: f32, to: f32) -> u32 {
    let owed = |t: f32| {
        if t <= 0.0 || iterations == 0 {
            return 0;
        }
        // The small allowance keeps 2 × (1/60) / (1/60) at 2 despite rounding.
        let passes = iterations as f32 * t / SEPARATION_PERIOD - 1e-3;
        (passes.ceil().max(1.0) as u64).min(u32::MAX as u64) as u32
    };
    owed(to).saturating_sub(owed(from))
}

/// Whether a sub-step sorts the particles: the first of each step always (the order decays as
/// the particles move, and every later stage reads them in it), and every one that separates
/// (whose neighbour hash the sort builds).
pub fn sorts_in_substep(params: &FluidParams, sub: &Substep) -> bool {
    sub.index == 0 || (params.collisions && sub.separation_passes(params) > 0)
}

/// How far a step has got through its sub-steps.
///
/// The sub-steps are planned again at the start of each one, from the velocities then, for what
/// is left of the step: a particle that the last sub-step's pressure flung towards an obstacle
/// must not cross it in the next (a 600 s sweep at 20 m/s showed two that did when the whole
/// step was planned from its start). The count only ever grows within a step, up to
/// [`FluidParams::max_substeps`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SubstepClock {
    /// Time left in the step, s.
    pub remaining: f32,
    /// Time already covered, s.
    pub elapsed: f32,
    /// Sub-steps started.
    pub taken: u32,
    /// Sub-steps still planned after the current one.
    pub left: u32,
}

/// One sub-step of a step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Substep {
    /// Its place in the step, from 0.
    pub index: u32,
    /// Its length, s.
    pub dt: f32,
    /// Where it starts and ends within the step, s.
    pub from: f32,
    /// See `from`.
    pub to: f32,
}

impl Substep {
    /// Separation passes due in this sub-step ([`separation_passes`]).
    pub fn separation_passes(&self, params: &FluidParams) -> u32 {
        separation_passes(params.separation_iterations, self.from, self.to)
    }
}

impl SubstepClock {
    /// A step of `dt` seconds, nothing taken yet.
    pub fn new(dt: f32) -> Self {
        Self {
            remaining: dt.max(0.0),
            ..Default::default()
        }
    }

    /// Whether the step is covered.
    pub fn done(&self) -> bool {
        self.taken > 0 && (self.left == 0 || self.remaining <= 0.0)
    }

    /// Starts the next sub-step, given how many equal sub-steps the plan now wants for the rest
    /// of the step; never fewer than were planned, never more than `max_substeps` in the step.
    pub fn start(&mut self, want: u32, max_substeps: u32) -> Substep {
        let cap = max_substeps.max(1).saturating_sub(self.taken).max(1);
        let n = want.max(self.left).clamp(1, cap);
        let dt = if n == 1 {
            self.remaining
        } else {
            self.remaining / n as f32
        };
        let sub = Substep {
            index: self.taken,
            dt,
            from: self.elapsed,
            to: self.elapsed + dt,
        };
        self.taken += 1;
        self.left = n - 1;
        self.elapsed = sub.to;
        self.remaining = if n == 1 { 0.0 } else { self.remaining - dt };
        sub
    }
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
    boundary::mark_solids(&mut state.grid, obstacles, &state.walls);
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
pub fn count_non_finite(
    positions: &mut [Vec2],
    velocities: &mut [Vec2],
    exec: &impl Executor,
) -> usize {
    map_chunks2(exec, positions, velocities, |_, p, v| {
        p.iter()
            .zip(v.iter())
            .filter(|(p, v)| !is_finite_particle(**p, **v))
            .count()
    })
    .into_iter()
    .sum()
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
    let mut pairs = positions.iter().zip(velocities.iter());
    if pairs.all(|(p, v)| is_finite_particle(*p, *v)) {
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
mod tests {
    use super::*;

    #[test]
    fn planning_on_many_threads_finds_the_same_sub_steps_as_on_one() {
        use crate::sim::BodyKind;
        use crate::sim::parallel::{ScopedThreads, Serial};
        let state = FluidState::new((200, 100), 0.01, 0.003);
        let params = FluidParams {
            max_substeps: 100,
            ..FluidParams::default()
        };
        // 40,000 particles, so that the passes are cut into parts; three fast ones in different
        // parts, most of them near the disk and flying at it (which moves at 3 m/s itself).
        let disk = Obstacle {
            position: Vec2::new(1.0, 0.5),
            velocity: Vec2::new(0.0, -3.0),
            radius: 0.05,
            kind: BodyKind::Draggable,
        };
        let n = 40_000;
        let positions: Vec<Vec2> = (0..n)
            .map(|k| Vec2::new((k % 200) as f32 * 0.01, (k / 200) as f32 * 0.005))
            .collect();
        for fast in [[20_080, 18_120, 10_100], [5, 24_085, 14_110]] {
            let mut velocities = vec![Vec2::new(0.1, -0.2); n];
            for (m, &k) in fast.iter().enumerate() {
                // Towards the disk, at 4, 8 and 12 m/s.
                let towards = (disk.position - positions[k]).normalize_or_zero();
                velocities[k] = towards * 4.0 * (m + 1) as f32;
            }
            for dt in [1.0 / 60.0, 1.0 / 20.0] {
                let one = plan_substeps(
                    &state,
                    &positions,
                    &velocities,
                    &[disk],
                    &params,
                    dt,
                    &Serial,
                );
                let many = plan_substeps(
                    &state,
                    &positions,
                    &velocities,
                    &[disk],
                    &params,
                    dt,
                    &ScopedThreads,
                );
                assert_eq!(one, many, "{fast:?} at dt {dt}");
                // The same as the one-pass rules of `cfl`, and the disk is what decides.
                let fastest = velocities.iter().map(|v| v.length()).fold(0.0, f32::max);
                let closing = cfl::obstacle_substeps(
                    &[disk],
                    &positions,
                    &velocities,
                    fastest,
                    dt,
                    2.0 * state.particle_radius,
                    params.max_substeps,
                );
                let speed = fastest.max(3.0) + params.gravity.length() * dt;
                let h = state.grid.cell_size;
                let cells = cfl::substeps(speed, dt, h, params.max_cfl, params.max_substeps);
                assert_eq!(one, cells.max(closing));
                assert!(
                    closing > cells,
                    "{closing} sub-steps for the disk, {cells} for speed"
                );
            }
        }
    }

    /// The passes of each of `n` equal sub-steps of a step of `dt`.
    fn spread(iterations: u32, dt: f32, n: u32) -> Vec<u32> {
        let mut clock = SubstepClock::new(dt);
        (0..n)
            .map(|k| {
                let sub = clock.start(n - k, 100);
                separation_passes(iterations, sub.from, sub.to)
            })
            .collect()
    }

    #[test]
    fn separation_budget_follows_simulated_time_not_sub_steps() {
        let frame = SEPARATION_PERIOD;
        for iterations in [0, 1, 2, 3, 7] {
            for n in 1..=10 {
                let passes = spread(iterations, frame, n);
                // A 60 Hz step runs exactly the count, however it is cut, at most one pass
                // more per sub-step than an even share.
                assert_eq!(
                    passes.iter().sum::<u32>(),
                    iterations,
                    "{iterations} over {n}"
                );
                assert!(
                    passes.iter().all(|&p| p <= iterations.div_ceil(n)),
                    "{passes:?}"
                );
            }
        }
        assert_eq!(spread(2, frame, 3), [1, 1, 0]);
        // A 1/10 s step in 10 sub-steps owes six frames' worth: 12 passes.
        assert_eq!(spread(2, 0.1, 10).iter().sum::<u32>(), 12);
        // A 1/120 s step owes half a frame: one pass (rounded up, never zero).
        assert_eq!(spread(2, frame / 2.0, 1), [1]);
        assert_eq!(spread(1, frame / 4.0, 1), [1]);
    }

    #[test]
    fn first_sub_step_always_sorts_and_separating_ones_do() {
        let params = FluidParams::default();
        let mut clock = SubstepClock::new(SEPARATION_PERIOD);
        let subs: Vec<Substep> = (0..3).map(|k| clock.start(3 - k, 10)).collect();
        let sorts: Vec<bool> = subs.iter().map(|s| sorts_in_substep(&params, s)).collect();
        assert_eq!(sorts, [true, true, false]);
        let off = FluidParams {
            separation_iterations: 0,
            ..params
        };
        let sorts: Vec<bool> = subs.iter().map(|s| sorts_in_substep(&off, s)).collect();
        assert_eq!(sorts, [true, false, false]);
    }

    #[test]
    fn a_step_replanned_mid_way_covers_its_time_and_never_shrinks_its_plan() {
        let dt = 1.0 / 60.0;
        let mut clock = SubstepClock::new(dt);
        // Planned as two; after the first the plan wants five for the rest; then one.
        let mut subs = vec![clock.start(2, 10)];
        subs.push(clock.start(5, 10));
        while !clock.done() {
            subs.push(clock.start(1, 10));
        }
        assert_eq!(subs.len(), 6);
        assert!((subs[0].dt - dt / 2.0).abs() < 1e-9);
        assert!(subs[1..].iter().all(|s| (s.dt - dt / 10.0).abs() < 1e-7));
        let total: f32 = subs.iter().map(|s| s.dt).sum();
        assert!((total - dt).abs() < 1e-7, "{total}");
        assert!(subs.windows(2).all(|w| w[0].to == w[1].from));
        // The cap holds: never more than max_substeps in one step.
        let mut capped = SubstepClock::new(dt);
        let mut n = 0;
        while !capped.done() {
            capped.start(50, 4);
            n += 1;
        }
        assert_eq!(n, 4);
        assert_eq!(capped.remaining, 0.0);
    }
}
