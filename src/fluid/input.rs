//! What the user asked for, gathered outside the fixed loop and consumed inside it.
//!
//! The sandbox's input systems (and the tests) write [`FluidInput`] during `Update`; the fixed
//! step drains it in [`FluidSystems::ApplyInput`]. Requests are
//! queued rather than read from `ButtonInput` inside `FixedUpdate`, where a click can be seen
//! twice or not at all depending on how many fixed steps a frame runs (Bevy issue #6183).

use super::{
    FluidGrid, FluidMessages, FluidSettings, FluidSystems, ObstacleBody, Particle, Position,
};
use crate::sim::{BodyKind, emitter};
use bevy::prelude::*;
use rand::SeedableRng;
use rand::rngs::StdRng;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(
        FixedUpdate,
        (
            apply_wall_edits,
            apply_spawns,
            apply_erases,
            apply_obstacle_edits,
            apply_drag,
        )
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

/// A change to the user's walls.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WallEdit {
    /// Cells whose centres lie within `radius` of `at` (and the cell under `at`).
    Disc {
        /// Centre, sim metres.
        at: Vec2,
        /// Brush radius, m.
        radius: f32,
        /// Paint (`true`) or erase.
        solid: bool,
    },
    /// Cells whose centres lie in the box with corners `a` and `b`.
    Box {
        /// One corner, sim metres.
        a: Vec2,
        /// The opposite corner.
        b: Vec2,
        /// Paint (`true`) or erase.
        solid: bool,
    },
}

/// A free body to drop in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyRequest {
    /// Centre, sim metres.
    pub at: Vec2,
    /// Radius, m.
    pub radius: f32,
    /// Density, kg/m³.
    pub density: f32,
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
    /// Free bodies to add.
    pub add_bodies: Vec<BodyRequest>,
    /// Walls to paint or erase.
    pub wall_edits: Vec<WallEdit>,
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
            (&solids, &state.walls),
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

/// Paints and erases wall cells; particles a new wall buries move to the nearest free point
/// (none is lost), and free bodies are pushed out of it.
fn apply_wall_edits(
    mut input: ResMut<FluidInput>,
    mut grid: ResMut<FluidGrid>,
    mut particles: Query<&mut Position, With<Particle>>,
    mut bodies: Query<&mut ObstacleBody>,
    mut messages: ResMut<FluidMessages>,
) {
    if input.wall_edits.is_empty() {
        return;
    }
    let state = &mut grid.0;
    let mut painted = false;
    for edit in input.wall_edits.drain(..) {
        let changed = match edit {
            WallEdit::Disc { at, radius, solid } => {
                state.walls.paint_disc(at, radius.clamp(0.0, 5.0), solid)
            }
            WallEdit::Box { a, b, solid } => state.walls.fill_box(a, b, solid),
        };
        painted |= !changed.is_empty() && state.walls.any();
    }
    if !painted {
        return;
    }
    let walls = &state.walls;
    let r = state.particle_radius;
    let mut stranded = 0;
    for mut p in &mut particles {
        if walls.contains(p.0) {
            match walls.relocate(p.0, r) {
                Some(q) => p.0 = q,
                None => stranded += 1,
            }
        }
    }
    if stranded > 0 {
        messages.push(format!(
            "{stranded} particle(s) are walled in with no free cell left"
        ));
    }
    for mut body in &mut bodies {
        if body.0.density().is_some() {
            let radius = body.0.radius;
            walls.push_disk_out(&mut body.0.position, radius);
        }
    }
}

fn apply_obstacle_edits(
    mut commands: Commands,
    mut input: ResMut<FluidInput>,
    obstacles: Query<Entity, With<ObstacleBody>>,
    grid: Res<FluidGrid>,
    mut messages: ResMut<FluidMessages>,
) {
    let tank = grid.0.tank;
    for at in input.add_obstacles.drain(..) {
        let at = at.clamp(tank.min, tank.max);
        commands.spawn(ObstacleBody(crate::sim::Obstacle::at_rest(
            at,
            NEW_OBSTACLE_RADIUS,
        )));
    }
    let size = grid.0.grid.interior_size();
    for body in input.add_bodies.drain(..) {
        let largest = 0.5 * size.min_element();
        let radius = body
            .radius
            .clamp(grid.0.grid.cell_size, largest.max(grid.0.grid.cell_size));
        let density = body.density.clamp(1.0, 100_000.0);
        if radius != body.radius || density != body.density {
            messages.push(format!(
                "body of radius {} m and density {} kg/m³ clamped to {radius:.3} m, {density:.0} kg/m³",
                body.radius, body.density
            ));
        }
        let lo = grid.0.grid.interior_min() + radius;
        let hi = (grid.0.grid.interior_max() - radius).max(lo);
        commands.spawn(ObstacleBody(crate::sim::Obstacle::free(
            body.at.clamp(lo, hi),
            radius,
            density,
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
/// the fluid feels the drag; released obstacles stop, free bodies keep what the water gave them,
/// and static ones never move.
fn apply_drag(
    input: Res<FluidInput>,
    mut obstacles: Query<(Entity, &mut ObstacleBody)>,
    time: Res<Time<Fixed>>,
) {
    let dt = time.timestep().as_secs_f32();
    for (entity, mut body) in &mut obstacles {
        let dragged = match (input.dragged, input.drag_target) {
            (Some(e), Some(target)) if e == entity && dt > 0.0 => {
                Some((target - body.0.position) / dt)
            }
            _ => None,
        };
        body.0.velocity = match (body.0.kind, dragged) {
            (BodyKind::Static, _) => Vec2::ZERO,
            (_, Some(v)) => v,
            (BodyKind::Free { .. }, None) => body.0.velocity,
            (BodyKind::Draggable, None) => Vec2::ZERO,
        };
    }
}
