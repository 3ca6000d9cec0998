//! A whole simulation in one value, for headless runs and the core's tests.
//!
//! [`Simulation::step`] reads as the recipe: plan sub-steps from the CFL rule, then run the
//! stages of [`super::step`] per sub-step, then measure. The sandbox runs the same stage functions
//! as ECS systems in the same order (on Bevy's task pool; here serially, with identical results).

use super::boundary::LeakCount;
use super::diagnostics::elapsed_ms;
use super::parallel::Serial;
use super::{
    FluidParams, FluidState, Obstacle, ProjectionStats, Scene, Slosh, StageTimes, StepDiagnostics,
    diagnostics, step,
};
use glam::{Mat2, Vec2};
use std::time::Instant;

/// Particles, obstacles, grid and settings of one running simulation.
#[derive(Clone, Debug)]
pub struct Simulation {
    /// Solver settings; may be changed between steps.
    pub params: FluidParams,
    /// Grid and scratch.
    pub state: FluidState,
    /// Particle positions, m.
    pub positions: Vec<Vec2>,
    /// Particle velocities, m/s.
    pub velocities: Vec<Vec2>,
    /// Particle affine velocity (APIC), columns `∇u`, `∇v`.
    pub affine: Vec<Mat2>,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Gravity before any tilt.
    pub base_gravity: Vec2,
    /// Tilting gravity, if on.
    pub slosh: Option<Slosh>,
    /// Simulated time, s.
    pub time: f64,
    /// Steps taken.
    pub steps: u64,
    /// The last step's measurements.
    pub diagnostics: StepDiagnostics,
    /// The name of the scene this came from.
    pub scene: String,
    /// The scene's time step, s.
    pub dt: f32,
}

impl Simulation {
    /// Sets up a scene (particles at rest, unless it resumes a snapshot).
    pub fn new(scene: Scene) -> Self {
        let n = scene.positions.len();
        let mut state = FluidState::new(scene.cells, scene.cell_size, scene.particle_radius);
        state.walls = scene.walls;
        if scene.pressure.len() == state.grid.pressure.len() {
            state.grid.pressure = scene.pressure;
        }
        state.splat.restore_flow(&state.grid, &scene.flow);
        let fill = |mut v: Vec<Vec2>| {
            v.resize(n, Vec2::ZERO);
            v
        };
        let mut affine = scene.affine;
        affine.resize(n, Mat2::ZERO);
        let mut sim = Self {
            base_gravity: scene.params.gravity,
            params: scene.params,
            state,
            velocities: fill(scene.velocities),
            affine,
            positions: scene.positions,
            obstacles: scene.obstacles,
            slosh: scene.slosh,
            time: scene.time,
            steps: scene.steps,
            diagnostics: StepDiagnostics::default(),
            scene: scene.name,
            dt: scene.dt,
        };
        step::update_density(&mut sim.state, &sim.positions, &Serial);
        sim.diagnostics = sim.measure();
        sim
    }

    /// Gravity at the current time (tilted when sloshing).
    pub fn gravity(&self) -> Vec2 {
        match &self.slosh {
            Some(s) => s.gravity(self.base_gravity, self.time),
            None => self.base_gravity,
        }
    }

    /// Advances by `dt` seconds, in as many sub-steps as the CFL rule asks (asked again at the
    /// start of every sub-step, [`step::SubstepClock`]).
    pub fn step(&mut self, dt: f32) -> &StepDiagnostics {
        let start = Instant::now();
        // What arrived between steps (an edit, a user's NaN) is checked before anything reads it.
        let mut non_finite =
            step::cull(&mut self.positions, &mut self.velocities, &mut self.affine);
        let gravity = self.gravity();
        self.params.gravity = gravity;
        let mut times = StageTimes::default();
        let mut iterations = 0;
        let mut last = ProjectionStats::default();
        let mut leaks = LeakCount::default();
        let mut clock = step::SubstepClock::new(dt);
        while !clock.done() {
            // Planned again from the velocities the last sub-step left, for the rest of the step.
            let want = step::plan_substeps(
                &self.state,
                &self.positions,
                &self.velocities,
                &self.obstacles,
                &self.params,
                clock.remaining,
                &Serial,
            );
            let sub = clock.start(want, self.params.max_substeps);
            let (stats, found) = self.substep(&sub, &mut times);
            last = stats;
            leaks += found;
            iterations += last.iterations;
            // What the sub-step produced is checked before anything reads it.
            non_finite += step::cull(&mut self.positions, &mut self.velocities, &mut self.affine);
        }
        let n = clock.taken;
        self.time += dt as f64;
        self.steps += 1;
        let t = Instant::now();
        let mut d = self.measure();
        times.diagnose = elapsed_ms(t);
        d.solver_iterations = iterations;
        d.solver_residual = last.residual;
        d.div_max = last.div_max;
        d.div_rms = last.div_rms;
        d.substeps = n;
        d.leaks = leaks.total();
        d.tunnelled = leaks.tunnelled;
        d.non_finite = non_finite;
        d.stages = times;
        d.step_ms = elapsed_ms(start);
        self.diagnostics = d;
        &self.diagnostics
    }

    /// The seven stages once, for sub-step `sub`.
    fn substep(
        &mut self,
        sub: &step::Substep,
        times: &mut StageTimes,
    ) -> (ProjectionStats, LeakCount) {
        let dt = sub.dt;
        let params = &self.params;
        let state = &mut self.state;
        let (pos, vel, aff) = (
            &mut self.positions[..],
            &mut self.velocities[..],
            &mut self.affine[..],
        );
        let t = Instant::now();
        step::integrate(state, pos, vel, &mut self.obstacles, params, dt, &Serial);
        times.integrate += elapsed_ms(t);
        let t = Instant::now();
        if step::sorts_in_substep(params, sub) {
            step::sort(state, pos, vel, aff, params, &Serial);
        }
        times.sort += elapsed_ms(t);
        let t = Instant::now();
        let passes = sub.separation_passes(params);
        step::separate(state, pos, params, passes, &Serial);
        times.separate += elapsed_ms(t);
        let t = Instant::now();
        let leaks = step::collide(state, pos, vel, &self.obstacles, params, dt, &Serial);
        times.collide += elapsed_ms(t);
        let t = Instant::now();
        step::to_grid(state, pos, vel, aff, params, &Serial);
        times.to_grid += elapsed_ms(t);
        let t = Instant::now();
        step::update_density(state, pos, &Serial);
        times.density += elapsed_ms(t);
        let t = Instant::now();
        let stats = step::project(state, params, dt, true, &Serial);
        step::couple(state, &mut self.obstacles, params, dt);
        times.project += elapsed_ms(t);
        let t = Instant::now();
        step::to_particles(state, pos, vel, aff, params, &Serial);
        times.to_particles += elapsed_ms(t);
        (stats, leaks)
    }

    /// Measures the current state (without solver figures or timings).
    pub fn measure(&self) -> StepDiagnostics {
        let rest_volume = self.positions.len() as f32 * self.state.particle_area();
        let mut d = diagnostics::measure(
            &self.state.grid,
            &self.positions,
            &self.velocities,
            self.state.particle_mass(),
            rest_volume,
            &Serial,
        );
        d.step = self.steps;
        d.t = self.time;
        d.body = super::bodies::first_free(&self.obstacles)
            .map(|o| diagnostics::read_body(&self.state.grid, o));
        d
    }

    /// A hash of every particle's position and velocity bits: equal hashes, identical states.
    pub fn state_hash(&self) -> u64 {
        state_hash(&self.positions, &self.velocities)
    }
}

/// FNV-1a over the bit patterns of positions and velocities.
pub fn state_hash(positions: &[Vec2], velocities: &[Vec2]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for v in positions.iter().chain(velocities) {
        for bits in [v.x.to_bits(), v.y.to_bits()] {
            for byte in bits.to_le_bytes() {
                h ^= byte as u64;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }
    h
}
