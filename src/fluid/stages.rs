//! One small system per stage, each handing the component slices to [`crate::sim::step`].

use super::{
    AffineVelocity, FluidGrid, FluidMessages, FluidSettings, FluidSubstep, FluidSubstepSystems,
    FluidSystems, ObstacleBody, Particle, Position, SimClock, SloshSettings, Velocity,
};
use crate::sim::boundary::LeakCount;
use crate::sim::diagnostics::elapsed_ms;
use crate::sim::parallel::{CHUNKS, Executor, Job};
use crate::sim::team::Team;
use crate::sim::{self, FluidParams, StageTimes, step};
use bevy::prelude::*;
use bevy::tasks::{ComputeTaskPool, TaskPool};
use bytemuck::TransparentWrapper;
use std::time::Instant;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<StepTeam>()
        .add_systems(
            FixedUpdate,
            (start_step, cull_non_finite, prepare_params, start_clock)
                .chain()
                .in_set(FluidSystems::Prepare),
        )
        .add_systems(FluidSubstep, plan_substep.in_set(FluidSubstepSystems::Plan))
        .add_systems(
            FluidSubstep,
            cull_non_finite.in_set(FluidSubstepSystems::Cull),
        )
        .add_systems(FixedUpdate, run_substeps.in_set(FluidSystems::Step))
        .add_systems(
            FluidSubstep,
            integrate.in_set(FluidSubstepSystems::Integrate),
        )
        .add_systems(FluidSubstep, sort.in_set(FluidSubstepSystems::Sort))
        .add_systems(FluidSubstep, separate.in_set(FluidSubstepSystems::Separate))
        .add_systems(FluidSubstep, collide.in_set(FluidSubstepSystems::Collide))
        .add_systems(FluidSubstep, to_grid.in_set(FluidSubstepSystems::ToGrid))
        .add_systems(FluidSubstep, density.in_set(FluidSubstepSystems::Density))
        .add_systems(FluidSubstep, project.in_set(FluidSubstepSystems::Project))
        .add_systems(FluidSubstep, couple.in_set(FluidSubstepSystems::Couple))
        .add_systems(
            FluidSubstep,
            to_particles.in_set(FluidSubstepSystems::ToParticles),
        );
}

/// The clamped solver parameters of this step, gravity tilt included.
#[derive(Resource, Clone, Debug, Default)]
pub struct ActiveParams(pub FluidParams);

/// This step's sub-steps, and what they measured so far.
#[derive(Resource, Clone, Debug, Default)]
pub struct SubstepPlan {
    /// How far the step has got through its sub-steps (re-planned at the start of each).
    pub clock: step::SubstepClock,
    /// The sub-step running now.
    pub current: step::Substep,
    /// Stage times, summed over the sub-steps, ms.
    pub times: StageTimes,
    /// Pressure iterations, summed.
    pub iterations: u32,
    /// The last projection.
    pub last: sim::ProjectionStats,
    /// Leaks the collision stages found, summed.
    pub leaks: LeakCount,
    /// Non-finite particles found (and removed), summed.
    pub non_finite: usize,
    /// When the fixed step started.
    pub started: Option<Instant>,
}

/// The particle query every stage uses.
pub type ParticleQuery<'w, 's> = Query<
    'w,
    's,
    (
        &'static mut Position,
        &'static mut Velocity,
        &'static mut AffineVelocity,
    ),
    With<Particle>,
>;

/// Particle entities with their state, for despawning particular ones.
type ParticleEntities<'w, 's> =
    Query<'w, 's, (Entity, &'static Position, &'static Velocity), With<Particle>>;

/// Calls `f` with the particles' positions, velocities and affine matrices as plain slices.
///
/// All particles share one table, so this is a zero-copy view. Should some particle ever sit in a
/// second table (a user inserted an extra component on it), the chunks are gathered into one
/// buffer and written back, which is correct but slower.
pub fn particle_slices<R>(
    query: &mut ParticleQuery,
    f: impl FnOnce(&mut [Vec2], &mut [Vec2], &mut [Mat2]) -> R,
) -> R {
    let chunks = query
        .contiguous_iter_mut()
        .expect("particle components are table components");
    let mut chunks: Vec<_> = chunks.collect();
    if chunks.len() <= 1 {
        let Some((p, v, a)) = chunks.pop() else {
            return f(&mut [], &mut [], &mut []);
        };
        let (mut p, mut v, mut a) = (p, v, a);
        return f(
            Position::peel_slice_mut(p.bypass_change_detection()),
            Velocity::peel_slice_mut(v.bypass_change_detection()),
            AffineVelocity::peel_slice_mut(a.bypass_change_detection()),
        );
    }
    let (mut ps, mut vs, mut as_) = (Vec::new(), Vec::new(), Vec::new());
    for (p, v, a) in &chunks {
        ps.extend(Position::peel_slice(p));
        vs.extend(Velocity::peel_slice(v));
        as_.extend(AffineVelocity::peel_slice(a));
    }
    let out = f(&mut ps, &mut vs, &mut as_);
    let mut k = 0;
    for (p, v, a) in &mut chunks {
        let n = p.len();
        Position::peel_slice_mut(p.bypass_change_detection()).copy_from_slice(&ps[k..k + n]);
        Velocity::peel_slice_mut(v.bypass_change_detection()).copy_from_slice(&vs[k..k + n]);
        AffineVelocity::peel_slice_mut(a.bypass_change_detection()).copy_from_slice(&as_[k..k + n]);
        k += n;
    }
    out
}

/// Starts the step's clock and clears what the last step measured.
fn start_step(mut plan: ResMut<SubstepPlan>) {
    *plan = SubstepPlan {
        started: Some(Instant::now()),
        ..default()
    };
}

/// Finds particles with a NaN or infinite position or velocity and despawns them, counting them
/// in the plan and saying so. Runs before the first sub-step (catching what arrived between
/// steps) and after every sub-step (catching what the step produced), so that a NaN never reaches
/// the grid, where it would poison every particle.
fn cull_non_finite(
    mut commands: Commands,
    mut particles: ParamSet<(ParticleQuery, ParticleEntities)>,
    mut plan: ResMut<SubstepPlan>,
    mut messages: ResMut<FluidMessages>,
    team: Res<StepTeam>,
) {
    let found = particle_slices(&mut particles.p0(), |p, v, _| {
        step::count_non_finite(p, v, team.get())
    });
    if found == 0 {
        return;
    }
    for (entity, p, v) in &particles.p1() {
        if !step::is_finite_particle(p.0, v.0) {
            commands.entity(entity).despawn();
        }
    }
    plan.non_finite += found;
    let message =
        format!("{found} particle(s) had a NaN or infinite position or velocity and were removed");
    warn!("{message}");
    messages.push(message);
}

fn prepare_params(
    settings: Res<FluidSettings>,
    slosh: Res<SloshSettings>,
    clock: Res<SimClock>,
    mut active: ResMut<ActiveParams>,
    mut messages: ResMut<FluidMessages>,
) {
    let (mut params, mut notes) = settings.to_params();
    if let Some(s) = slosh.to_slosh(&mut notes) {
        params.gravity = s.gravity(params.gravity, clock.time);
    }
    for n in notes {
        messages.push(n);
    }
    active.0 = params;
}

/// Starts the step's sub-step clock; [`plan_substep`] plans each sub-step as it comes.
fn start_clock(time: Res<Time<Fixed>>, mut plan: ResMut<SubstepPlan>) {
    plan.clock = step::SubstepClock::new(time.timestep().as_secs_f32());
}

/// Plans the rest of the step from the velocities now (the CFL rule and the obstacles), and
/// starts the next sub-step.
fn plan_substep(
    mut particles: ParticleQuery,
    obstacles: Query<&ObstacleBody>,
    grid: Res<FluidGrid>,
    active: Res<ActiveParams>,
    mut plan: ResMut<SubstepPlan>,
    team: Res<StepTeam>,
) {
    let solids: Vec<sim::Obstacle> = obstacles.iter().map(|o| o.0).collect();
    let remaining = plan.clock.remaining;
    let want = particle_slices(&mut particles, |pos, v, _| {
        step::plan_substeps(&grid.0, pos, v, &solids, &active.0, remaining, team.get())
    });
    plan.current = plan.clock.start(want, active.0.max_substeps);
}

/// Runs [`FluidSubstep`] until the step's time is covered.
fn run_substeps(world: &mut World) {
    while !world.resource::<SubstepPlan>().clock.done() {
        world.run_schedule(FluidSubstep);
    }
}

/// The executor of the step's stages: a [`Team`] as large as the compute pool but no larger
/// than [`CHUNKS`], made at its first use (after the pool is configured).
///
/// A stage posts a dozen batches a sub-step, and the pressure solve dozens of kernels of
/// 10–50 µs. Bevy's task pool wakes sleeping threads for each scope, which costs about as much
/// as a short kernel: on the 16-core device a pass over the particles (`integrate`) took
/// 0.16 ms on one thread and 0.45 ms on sixteen. The team's helpers spin between batches
/// instead, and are sent to sleep once the step is measured ([`Team::rest`]), so that
/// rendering and the rest of the frame have the cores. The jobs are cut the same way for any
/// executor, so the results are the same bits.
///
/// The stages cut their work into [`CHUNKS`] jobs (the splat's merge and the grid packing
/// before the gather into twice as many short ones), so helpers beyond that mostly spin and
/// contend: on the 16-core device a team of sixteen took 12.4 ms a step at res 200
/// where eight took 11.4 (the solve 6.5 against 5.9 ms).
#[derive(Resource, Default)]
pub struct StepTeam(std::sync::OnceLock<Team>);

impl StepTeam {
    /// The team, made on first use.
    pub fn get(&self) -> &Team {
        self.0
            .get_or_init(|| Team::new(TaskPoolExecutor.threads().min(CHUNKS)))
    }
}

/// Runs the core's jobs on Bevy's compute task pool (the calling thread helps).
#[derive(Clone, Copy, Debug, Default)]
pub struct TaskPoolExecutor;

impl Executor for TaskPoolExecutor {
    fn run<'a>(&self, jobs: Vec<Job<'a>>) {
        if jobs.len() <= 1 {
            jobs.into_iter().for_each(|job| job());
            return;
        }
        ComputeTaskPool::get_or_init(TaskPool::default).scope(|s| {
            for job in jobs {
                s.spawn(async move { job() });
            }
        });
    }

    fn threads(&self) -> usize {
        // The calling thread helps run a scope's jobs.
        ComputeTaskPool::get_or_init(TaskPool::default)
            .thread_num()
            .max(1)
    }
}

fn integrate(
    mut grid: ResMut<FluidGrid>,
    mut particles: ParticleQuery,
    mut obstacles: Query<&mut ObstacleBody>,
    active: Res<ActiveParams>,
    mut plan: ResMut<SubstepPlan>,
    team: Res<StepTeam>,
) {
    let t = Instant::now();
    let mut solids: Vec<sim::Obstacle> = obstacles.iter().map(|o| o.0).collect();
    let dt = plan.current.dt;
    particle_slices(&mut particles, |p, v, _| {
        step::integrate(&mut grid.0, p, v, &mut solids, &active.0, dt, team.get())
    });
    for (mut body, moved) in obstacles.iter_mut().zip(solids) {
        body.0 = moved;
    }
    plan.times.integrate += elapsed_ms(t);
}

fn sort(
    mut grid: ResMut<FluidGrid>,
    mut particles: ParticleQuery,
    active: Res<ActiveParams>,
    mut plan: ResMut<SubstepPlan>,
    team: Res<StepTeam>,
) {
    if !step::sorts_in_substep(&active.0, &plan.current) {
        return;
    }
    let t = Instant::now();
    particle_slices(&mut particles, |p, v, a| {
        step::sort(&mut grid.0, p, v, a, &active.0, team.get())
    });
    plan.times.sort += elapsed_ms(t);
}

fn separate(
    mut grid: ResMut<FluidGrid>,
    mut particles: ParticleQuery,
    active: Res<ActiveParams>,
    mut plan: ResMut<SubstepPlan>,
    team: Res<StepTeam>,
) {
    let passes = plan.current.separation_passes(&active.0);
    if passes == 0 {
        return;
    }
    let t = Instant::now();
    particle_slices(&mut particles, |p, _, _| {
        step::separate(&mut grid.0, p, &active.0, passes, team.get())
    });
    plan.times.separate += elapsed_ms(t);
}

fn collide(
    mut grid: ResMut<FluidGrid>,
    mut particles: ParticleQuery,
    obstacles: Query<&ObstacleBody>,
    active: Res<ActiveParams>,
    mut plan: ResMut<SubstepPlan>,
    team: Res<StepTeam>,
) {
    let t = Instant::now();
    let solids: Vec<sim::Obstacle> = obstacles.iter().map(|o| o.0).collect();
    let dt = plan.current.dt;
    let leaks = particle_slices(&mut particles, |p, v, _| {
        step::collide(&mut grid.0, p, v, &solids, &active.0, dt, team.get())
    });
    plan.leaks += leaks;
    plan.times.collide += elapsed_ms(t);
}

fn to_grid(
    mut grid: ResMut<FluidGrid>,
    mut particles: ParticleQuery,
    active: Res<ActiveParams>,
    mut plan: ResMut<SubstepPlan>,
    team: Res<StepTeam>,
) {
    let t = Instant::now();
    particle_slices(&mut particles, |p, v, a| {
        step::to_grid(&mut grid.0, p, v, a, &active.0, team.get())
    });
    plan.times.to_grid += elapsed_ms(t);
}

fn density(
    mut grid: ResMut<FluidGrid>,
    mut particles: ParticleQuery,
    mut plan: ResMut<SubstepPlan>,
    team: Res<StepTeam>,
) {
    let t = Instant::now();
    particle_slices(&mut particles, |p, _, _| {
        step::update_density(&mut grid.0, p, team.get())
    });
    plan.times.density += elapsed_ms(t);
}

fn project(
    mut grid: ResMut<FluidGrid>,
    active: Res<ActiveParams>,
    mut plan: ResMut<SubstepPlan>,
    team: Res<StepTeam>,
) {
    let t = Instant::now();
    // Only the last sub-step's divergence reaches the diagnostics.
    let last = plan.clock.left == 0;
    let stats = step::project(&mut grid.0, &active.0, plan.current.dt, last, team.get());
    plan.iterations += stats.iterations;
    plan.last = stats;
    plan.times.project += elapsed_ms(t);
}

fn couple(
    grid: Res<FluidGrid>,
    mut obstacles: Query<&mut ObstacleBody>,
    active: Res<ActiveParams>,
    mut plan: ResMut<SubstepPlan>,
) {
    let t = Instant::now();
    let mut bodies: Vec<sim::Obstacle> = obstacles.iter().map(|o| o.0).collect();
    if bodies.iter().all(|o| o.density().is_none()) {
        return;
    }
    step::couple(&grid.0, &mut bodies, &active.0, plan.current.dt);
    for (mut body, moved) in obstacles.iter_mut().zip(bodies) {
        body.0 = moved;
    }
    plan.times.project += elapsed_ms(t);
}

fn to_particles(
    mut grid: ResMut<FluidGrid>,
    mut particles: ParticleQuery,
    active: Res<ActiveParams>,
    mut plan: ResMut<SubstepPlan>,
    team: Res<StepTeam>,
) {
    let t = Instant::now();
    particle_slices(&mut particles, |p, v, a| {
        step::to_particles(&mut grid.0, p, v, a, &active.0, team.get())
    });
    plan.times.to_particles += elapsed_ms(t);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_team_is_the_compute_pool_but_never_more_threads_than_a_stage_has_jobs() {
        let pool = TaskPoolExecutor.threads();
        let team = StepTeam::default();
        assert_eq!(team.get().threads(), pool.min(CHUNKS), "pool of {pool}");
        assert!(team.get().threads() >= 1);
        // Made once: the same team serves every stage.
        assert!(std::ptr::eq(team.get(), team.get()));
    }
}
