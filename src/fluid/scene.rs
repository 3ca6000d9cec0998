//! Loading scenes: despawn the old particles and obstacles, spawn the new ones, reset the grid.

use super::{
    FluidMessages, FluidSystems, ObstacleBody, Particle, Position, SceneSettings, SloshSettings,
    StepControl,
};
use crate::sim::{
    FluidState, SceneConfig, SceneKind,
    scene::{MAX_RESOLUTION, MIN_RESOLUTION},
};
use bevy::prelude::*;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(
        FixedUpdate,
        load_scene_on_change
            .in_set(FluidSystems::ApplyInput)
            .before(super::input::ApplyInputSystems),
    );
}

/// The grid and the stages' scratch (the core's [`FluidState`]).
#[derive(Resource)]
pub struct FluidGrid(pub FluidState);

/// Simulated time since the scene was loaded.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct SimClock {
    /// Simulated seconds.
    pub time: f64,
    /// Fixed steps taken.
    pub steps: u64,
}

/// Rebuilds the scene at start-up, whenever [`SceneSettings`] differ from what is loaded, and
/// when [`FluidInput::reset`](super::FluidInput) asks.
fn load_scene_on_change(world: &mut World, mut loaded: Local<Option<SceneSettings>>) {
    let wanted = world.resource::<SceneSettings>().clone();
    let reset = std::mem::take(&mut world.resource_mut::<super::FluidInput>().reset);
    if reset || loaded.as_ref() != Some(&wanted) || !world.contains_resource::<FluidGrid>() {
        reload_scene(world);
        *loaded = Some(world.resource::<SceneSettings>().clone());
    }
}

/// Despawns every particle and obstacle and spawns the scene [`SceneSettings`] names, clamping an
/// out-of-range resolution with a message.
pub fn reload_scene(world: &mut World) {
    let mut settings = world.resource::<SceneSettings>().clone();
    let clamped = settings.resolution.clamp(MIN_RESOLUTION, MAX_RESOLUTION);
    if clamped != settings.resolution {
        world.resource_mut::<FluidMessages>().push(format!(
            "resolution {} is out of range [{MIN_RESOLUTION}, {MAX_RESOLUTION}]; using {clamped}",
            settings.resolution
        ));
        settings.resolution = clamped;
        world
            .resource_mut::<SceneSettings>()
            .bypass_change_detection()
            .resolution = clamped;
    }
    let slosh_settings = world.resource::<SloshSettings>().clone();
    let mut notes = Vec::new();
    let slosh = SloshSettings {
        enabled: true,
        ..slosh_settings.clone()
    }
    .to_slosh(&mut notes)
    .unwrap_or_default();
    let config = SceneConfig {
        kind: settings.scene,
        resolution: Some(settings.resolution),
        slosh,
    };
    let scene = match config.build() {
        Ok(scene) => scene,
        Err(err) => {
            world
                .resource_mut::<FluidMessages>()
                .push(format!("cannot build scene: {err}"));
            return;
        }
    };
    let old: Vec<Entity> = world
        .query_filtered::<Entity, Or<(With<Particle>, With<ObstacleBody>)>>()
        .iter(world)
        .collect();
    for e in old {
        world.despawn(e);
    }
    world.spawn_batch(scene.positions.iter().map(|&p| (Particle, Position(p))));
    for o in &scene.obstacles {
        world.spawn(ObstacleBody(*o));
    }
    world.insert_resource(FluidGrid(FluidState::new(
        scene.cells,
        scene.cell_size,
        scene.particle_radius,
    )));
    world.insert_resource(SimClock::default());
    if settings.scene == SceneKind::Slosh && !slosh_settings.enabled {
        world.resource_mut::<SloshSettings>().enabled = true;
    }
    let control = world.resource::<StepControl>().clone();
    *world.resource_mut::<StepControl>() = StepControl {
        step_requests: 0,
        ..control
    };
    info!(
        "loaded {} at resolution {}: {} particles",
        settings.scene,
        settings.resolution,
        scene.positions.len()
    );
}
