//! The step's measurements as a resource, with a short history for the panel's plots.

use super::stages::{ParticleQuery, StepTeam, particle_slices};
use super::{FluidGrid, FluidSystems, ObstacleBody, SimClock, StepControl, SubstepPlan};
use crate::sim::{StepDiagnostics, diagnostics};
use bevy::prelude::*;
use std::collections::VecDeque;
use std::time::Instant;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(FixedUpdate, diagnose.in_set(FluidSystems::Diagnose));
}

/// Steps of history kept (10 s at 60 Hz).
pub const HISTORY_LEN: usize = 600;

/// The last step's measurements and the recent history.
#[derive(Resource, Clone, Debug, Default)]
pub struct FluidDiagnostics {
    /// The last step.
    pub last: StepDiagnostics,
    /// Recent steps, oldest first.
    pub history: VecDeque<StepDiagnostics>,
    /// Leaks found since the scene was loaded.
    pub total_leaks: usize,
    /// Non-finite particles found (and removed) since the scene was loaded.
    pub total_non_finite: usize,
}

fn diagnose(
    mut particles: ParticleQuery,
    grid: Res<FluidGrid>,
    mut clock: ResMut<SimClock>,
    mut plan: ResMut<SubstepPlan>,
    mut control: ResMut<StepControl>,
    (time, obstacles, team): (Res<Time<Fixed>>, Query<&ObstacleBody>, Res<StepTeam>),
    mut out: ResMut<FluidDiagnostics>,
) {
    let t = Instant::now();
    clock.time += time.timestep().as_secs_f64();
    clock.steps += 1;
    if control.paused && control.step_requests > 0 {
        control.step_requests -= 1;
    }
    let state = &grid.0;
    let mut d = particle_slices(&mut particles, |p, v, _| {
        let rest_volume = p.len() as f32 * state.particle_area();
        diagnostics::measure(
            &state.grid,
            p,
            v,
            state.particle_mass(),
            rest_volume,
            team.get(),
        )
    });
    // The step's last batch: the team's helpers may sleep until the next step.
    team.get().rest();
    plan.times.diagnose = t.elapsed().as_secs_f32() * 1000.0;
    d.step = clock.steps;
    d.t = clock.time;
    d.solver_iterations = plan.iterations;
    d.solver_residual = plan.last.residual;
    d.div_max = plan.last.div_max;
    d.div_rms = plan.last.div_rms;
    d.substeps = plan.clock.taken;
    d.leaks = plan.leaks.total();
    d.tunnelled = plan.leaks.tunnelled;
    d.non_finite = plan.non_finite;
    d.body = obstacles
        .iter()
        .map(|o| o.0)
        .find(|o| o.density().is_some())
        .map(|o| diagnostics::read_body(&state.grid, &o));
    if clock.steps == 1 {
        out.total_leaks = 0;
        out.total_non_finite = 0;
    }
    out.total_leaks += d.leaks;
    out.total_non_finite += d.non_finite;
    d.stages = plan.times;
    d.step_ms = plan
        .started
        .map(|s| s.elapsed().as_secs_f32() * 1000.0)
        .unwrap_or_default();
    out.last = d;
    out.history.push_back(d);
    while out.history.len() > HISTORY_LEN {
        out.history.pop_front();
    }
}
