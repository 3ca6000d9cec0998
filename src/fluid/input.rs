//! What the user asked for, gathered outside the fixed loop and consumed inside it.
//!
//! The sandbox's input systems (and the tests) write [`FluidInput`] during `Update`; the fixed
//! step drains it in [`FluidSystems::ApplyInput`](super::FluidSystems::ApplyInput). Requests are
//! queued rather than read from `ButtonInput` inside `FixedUpdate`, where a click can be seen
//! twice or not at all depending on how many fixed steps a frame runs (Bevy issue #6183).

use super::{
    FluidGrid, FluidMessages, FluidSettings, FluidSystems, ObstacleBody, Particle, Position,
};
use crate::sim::emitter;
use bevy::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(
        FixedUpdate,
        (apply_spawns, apply_erases, apply_obstacle_edits, apply_drag)
            .chain()
            .in_set(ApplyInputSystems)
            .in_set(FluidSystems::ApplyInput),
    );
}

/// The input systems inside [`FluidSystems::ApplyInput`], after scene loading.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ApplyInputSystems;

/// A burst of water to add.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpawnRequest {
    /// Centre, sim metres.
    pub at: Vec2,
    /// Particles to add.
    pub count: usize,
}

/// Particles to remove.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EraseRequest {
    /// Centre, sim metres.
    pub at: Vec2,
    /// Radius, m.
    pub radius: f32,
}

/// Requests from the user for the next fixed step.
#[derive(Resource, Clone, Debug, Default)]
pub struct FluidInput {
    /// Where the dragged obstacle should be at the end of the next step, if one is dragged.
    pub drag_target: Option<Vec2>,
    /// The obstacle being dragged.
    pub dragged: Option<Entity>,
    /// Bursts of water to add.
    pub spawns: Vec<SpawnRequest>,
    /// Regions to clear.
    pub erases: Vec<EraseRequest>,
    /// Obstacles to add (positions, radius 0.15 m).
    pub add_obstacles: Vec<Vec2>,
    /// Remove the most recently added obstacle.
    pub remove_obstacle: bool,
    /// Reload the current scene.
    pub reset: bool,
}

/// Radius of obstacles added from the sandbox, m (the tank scene's).
pub const NEW_OBSTACLE_RADIUS: f32 = 0.15;

#[expect(
    clippy::too_many_arguments,
    reason = "a Bevy system: the cap, the grid and the obstacles all bear on a spawn"
)]
fn apply_spawns(
    mut commands: Commands,
    mut input: ResMut<FluidInput>,
    grid: Res<FluidGrid>,
    settings: Res<FluidSettings>,
    particles: Query<(), With<Particle>>,
    obstacles: Query<&ObstacleBody>,
    mut messages: ResMut<FluidMessages>,
    mut rng: Local<Option<StdRng>>,
) {
    if input.spawns.is_empty() {
        return;
    }
    let rng = rng.get_or_insert_with(|| StdRng::seed_from_u64(0x5eed));
    let solids: Vec<_> = obstacles.iter().map(|o| o.0).collect();
    let mut total = particles.iter().count();
    let mut notes = Vec::new();
    let cap = settings.particle_cap(&mut notes);
    for n in notes {
        messages.push(n);
    }
    for request in input.spawns.drain(..) {
        let room = cap.saturating_sub(total);
        if request.count > room {
            messages.push(format!(
                "spawn of {} refused: the cap is {cap} particles and {total} exist",
                request.count
            ));
            continue;
        }
        let state = &grid.0;
        let (lo, hi) = (state.grid.interior_min(), state.grid.interior_max());
        if !(request.at.cmpge(lo).all() && request.at.cmple(hi).all()) {
            messages.push(format!(
                "spawn at ({:.2}, {:.2}) m refused: outside the tank",
                request.at.x, request.at.y
            ));
            continue;
        }
        let positions = emitter::spawn_blob(
            request.at,
            request.count,
            state.particle_radius,
            state.tank,
            &solids,
            rng,
        );
        if positions.len() < request.count {
            messages.push(format!(
                "only {} of {} particles fitted",
                positions.len(),
                request.count
            ));
        }
        total += positions.len();
        commands.spawn_batch(positions.into_iter().map(|p| (Particle, Position(p))));
    }
}

fn apply_erases(
    mut commands: Commands,
    mut input: ResMut<FluidInput>,
    particles: Query<(Entity, &Position), With<Particle>>,
) {
    for request in input.erases.drain(..) {
        let r2 = request.radius * request.radius;
        for (entity, p) in &particles {
            if p.0.distance_squared(request.at) <= r2 {
                commands.entity(entity).despawn();
            }
        }
    }
}

fn apply_obstacle_edits(
    mut commands: Commands,
    mut input: ResMut<FluidInput>,
    obstacles: Query<Entity, With<ObstacleBody>>,
    grid: Res<FluidGrid>,
) {
    let tank = grid.0.tank;
    for at in input.add_obstacles.drain(..) {
        let at = at.clamp(tank.min, tank.max);
        commands.spawn(ObstacleBody(crate::sim::Obstacle::at_rest(
            at,
            NEW_OBSTACLE_RADIUS,
        )));
    }
    if std::mem::take(&mut input.remove_obstacle)
        && let Some(last) = obstacles.iter().max_by_key(|e| e.index())
    {
        commands.entity(last).despawn();
        if input.dragged == Some(last) {
            input.dragged = None;
        }
    }
}

/// Gives the dragged obstacle the velocity that carries it to the cursor over one fixed step, so
/// the fluid feels the drag; released obstacles stop.
fn apply_drag(
    input: Res<FluidInput>,
    mut obstacles: Query<(Entity, &mut ObstacleBody)>,
    time: Res<Time<Fixed>>,
) {
    let dt = time.timestep().as_secs_f32();
    for (entity, mut body) in &mut obstacles {
        body.0.velocity = match (input.dragged, input.drag_target) {
            (Some(e), Some(target)) if e == entity && dt > 0.0 => (target - body.0.position) / dt,
            _ => Vec2::ZERO,
        };
    }
}
