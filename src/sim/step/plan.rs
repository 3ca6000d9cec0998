//! Planning a step's sub-steps: how many the CFL rule asks for, how far each has got, and what
//! each one runs (the separation passes due in it, whether it sorts).
//!
//! A step is cut only when something would move too far in it (Bridson, §7: FLIP tolerates a
//! CFL number of about 5), and the plan is made again at the start of every sub-step from the
//! velocities then ([`SubstepClock`]).

use super::super::lanes::max_in_lanes;
use super::super::parallel::{Executor, chunk_bounds, map_ranges};
use super::super::{FluidParams, Obstacle, cfl};
use super::FluidState;
use glam::Vec2;

/// Sub-steps for a step of `dt`: as many as the CFL rule asks for the fastest particle or
/// obstacle (after gravity acts for `dt`), and as many as anything closing on an obstacle needs
/// ([`cfl::obstacle_substeps`]). The sandbox and [`Simulation`](crate::sim::Simulation) both plan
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
        max_in_lanes(&velocities[r], |v| v.length_squared())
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

/// `f` over the particles `0..n`: in [`CHUNKS`](crate::sim::parallel::CHUNKS) parts on `exec` from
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
