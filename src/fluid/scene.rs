//! Loading scenes: ask the asset server for the scene file, and when it arrives (or changes on
//! disk) despawn the old particles and obstacles, spawn the new ones and reset the grid.
//!
//! A file that fails to load or build leaves the running scene as it is: the error goes to
//! [`SceneFileState::error`] and the panel, and the last good scene keeps running.

use super::{
    AffineVelocity, FluidMessages, FluidSettings, FluidSystems, ObstacleBody, Particle, Position,
    SceneSettings, SceneSource, SloshSettings, StepControl, Velocity,
};
use crate::scene_file::{SceneAsset, SceneDir, SceneLoadError, asset_path};
use crate::sim::{
    Advection, FluidState, SceneSpec, SloshMode, Transfer,
    scene::{MAX_RESOLUTION, MIN_RESOLUTION},
    scene_spec::GridLayout,
};
use bevy::asset::AssetLoadFailedEvent;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use std::time::{Duration, Instant};

pub(super) fn plugin(app: &mut App) {
    crate::scene_file::plugin(app);
    app.init_resource::<SceneFileState>()
        .add_systems(PreUpdate, (request_scene_file, receive_scene_file).chain())
        .add_systems(
            FixedUpdate,
            load_scene_on_change
                .in_set(FluidSystems::ApplyInput)
                .before(super::input::ApplyInputSystems),
        );
}

/// The grid and the stages' scratch (the core's [`FluidState`]).
#[derive(Resource)]
pub struct FluidGrid(pub FluidState);

/// Simulated time since the scene was loaded (or since the session a snapshot resumes began).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct SimClock {
    /// Simulated seconds.
    pub time: f64,
    /// Fixed steps taken.
    pub steps: u64,
}

/// The scene file asked for, the last one that loaded, and what went wrong since.
#[derive(Resource, Default)]
pub struct SceneFileState {
    /// The source asked for.
    pub requested: Option<SceneSource>,
    /// Its asset.
    pub handle: Option<Handle<SceneAsset>>,
    /// The source [`Self::spec`] came from.
    pub source: Option<SceneSource>,
    /// The last scene that loaded.
    pub spec: Option<SceneSpec>,
    /// Counts the specs that arrived (each one rebuilds the scene).
    pub generation: u64,
    /// The last load or build error, cleared by the next good load.
    pub error: Option<String>,
}

impl SceneFileState {
    /// Whether what [`SceneSettings`] asks for has arrived or failed.
    pub fn settled(&self, wanted: &SceneSource) -> bool {
        self.requested.as_ref() == Some(wanted)
            && (self.source.as_ref() == Some(wanted) || self.error.is_some())
    }
}

/// What is running: the spec it was built from and its grid layout (for saving).
#[derive(Resource, Clone, Debug)]
pub struct LoadedScene {
    /// The spec as loaded (the running walls and bodies are in the world).
    pub spec: SceneSpec,
    /// The grid it was built on.
    pub layout: GridLayout,
    /// Resolution it runs at.
    pub resolution: u32,
}

/// Asks the asset server for the scene [`SceneSettings`] names, when it changes.
fn request_scene_file(
    settings: Res<SceneSettings>,
    server: Res<AssetServer>,
    dir: Option<Res<SceneDir>>,
    mut state: ResMut<SceneFileState>,
    mut messages: ResMut<FluidMessages>,
) {
    if state.requested.as_ref() == Some(&settings.scene) {
        return;
    }
    state.requested = Some(settings.scene.clone());
    let path = match &settings.scene {
        SceneSource::Builtin(kind) => asset_path(Some(*kind), None, None),
        SceneSource::File(file) => asset_path(None, Some(file), dir.as_deref()),
    };
    match path {
        Ok(path) => {
            state.error = None;
            state.handle = Some(server.load(path));
        }
        Err(e) => {
            messages.push(e.clone());
            state.error = Some(e);
            state.handle = None;
        }
    }
}

/// Takes a scene file that loaded (or changed on disk) as the next scene, or reports why not.
fn receive_scene_file(
    mut events: MessageReader<AssetEvent<SceneAsset>>,
    mut failures: MessageReader<AssetLoadFailedEvent<SceneAsset>>,
    assets: Res<Assets<SceneAsset>>,
    mut state: ResMut<SceneFileState>,
    mut fluid: ResMut<FluidSettings>,
    mut slosh: ResMut<SloshSettings>,
    mut messages: ResMut<FluidMessages>,
) {
    let Some(id) = state.handle.as_ref().map(|h| h.id()) else {
        failures.clear();
        events.clear();
        return;
    };
    for failure in failures.read() {
        if failure.id != id {
            continue;
        }
        // Named as the user named it, not by its asset path.
        let file = match &state.requested {
            Some(SceneSource::File(path)) => path.display().to_string(),
            Some(SceneSource::Builtin(kind)) => format!("assets/scenes/{}", kind.file_name()),
            None => failure.path.to_string(),
        };
        let message = match &failure.error {
            bevy::asset::AssetLoadError::AssetLoaderError(e) => e
                .error()
                .downcast_ref::<SceneLoadError>()
                .map(|e| format!("{file}:{}", e.error))
                .unwrap_or_else(|| e.to_string()),
            other => format!("{file}: {other}"),
        };
        let message = format!("scene file refused: {message}");
        messages.push(message.clone());
        state.error = Some(message);
    }
    // A load, and every reload after an edit, ends with one `LoadedWithDependencies` (the
    // `Modified` that comes with a reload would rebuild the scene a second time).
    let arrived = events.read().any(|e| e.is_loaded_with_dependencies(id));

    if !arrived {
        return;
    }
    let Some(asset) = assets.get(id) else { return };
    let spec = asset.0.clone();
    fluid.gravity = spec.gravity;
    fluid.sub_cell_surface = spec.sub_cell_surface;
    fluid.cut_solid_faces = spec.cut_solid_faces;
    fluid.apic = spec.transfer == Transfer::Apic;
    fluid.midpoint_advection = spec.advection == Advection::Midpoint;
    fluid.separation_distance = spec.separation_distance;
    match spec.slosh {
        Some(s) => {
            *slosh = SloshSettings {
                enabled: true,
                switch: s.mode == SloshMode::Switch,
                period: s.period,
                tilt_degrees: s.tilt_degrees,
            }
        }
        None => slosh.enabled = false,
    }
    state.spec = Some(spec);
    state.source = state.requested.clone();
    state.generation += 1;
    state.error = None;
}

/// Rebuilds the scene when a scene file arrives, when [`SceneSettings::resolution`] changes,
/// and when [`FluidInput::reset`](super::FluidInput) asks.
fn load_scene_on_change(world: &mut World, mut loaded: Local<Option<(u64, Option<u32>)>>) {
    let reset = std::mem::take(&mut world.resource_mut::<super::FluidInput>().reset);
    let settings = world.resource::<SceneSettings>().clone();
    let state = world.resource::<SceneFileState>();
    if state.source.as_ref() != Some(&settings.scene) || state.spec.is_none() {
        return;
    }
    let key = (state.generation, settings.resolution);
    if reset || *loaded != Some(key) || !world.contains_resource::<FluidGrid>() {
        *loaded = Some(key);
        reload_scene(world);
    }
}

/// Despawns every particle and obstacle and spawns the loaded scene at the resolution
/// [`SceneSettings`] asks for (clamped, with a message). A scene that does not build leaves
/// everything as it was and reports why.
pub fn reload_scene(world: &mut World) {
    let Some(spec) = world.resource::<SceneFileState>().spec.clone() else {
        return;
    };
    let mut resolution = world.resource::<SceneSettings>().resolution;
    if let Some(res) = resolution {
        let clamped = res.clamp(MIN_RESOLUTION, MAX_RESOLUTION);
        if clamped != res {
            world.resource_mut::<FluidMessages>().push(format!(
                "resolution {res} is out of range [{MIN_RESOLUTION}, {MAX_RESOLUTION}]; using {clamped}"
            ));
            world
                .resource_mut::<SceneSettings>()
                .bypass_change_detection()
                .resolution = Some(clamped);
            resolution = Some(clamped);
        }
    }
    let scene = match spec.build(resolution) {
        Ok(scene) => scene,
        Err(err) => {
            let message = format!("cannot build scene {}: {err}", spec.name);
            world.resource_mut::<FluidMessages>().push(message.clone());
            world.resource_mut::<SceneFileState>().error = Some(message);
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
    let count = scene.positions.len();
    world.spawn_batch(
        scene
            .positions
            .iter()
            .zip(&scene.velocities)
            .zip(&scene.affine)
            .map(|((&p, &v), &a)| (Particle, Position(p), Velocity(v), AffineVelocity(a))),
    );
    for o in &scene.obstacles {
        world.spawn(ObstacleBody(*o));
    }
    let mut state = FluidState::new(scene.cells, scene.cell_size, scene.particle_radius);
    state.walls = scene.walls.clone();
    if scene.pressure.len() == state.grid.pressure.len() {
        state.grid.pressure.clone_from(&scene.pressure);
    }
    state.splat.restore_flow(&state.grid, &scene.flow);
    world.insert_resource(FluidGrid(state));
    world.insert_resource(SimClock {
        time: scene.time,
        steps: scene.steps,
    });
    world.insert_resource(LoadedScene {
        layout: spec.grid_at(scene.resolution),
        resolution: scene.resolution,
        spec,
    });
    let control = world.resource::<StepControl>().clone();
    *world.resource_mut::<StepControl>() = StepControl {
        step_requests: 0,
        ..control
    };
    info!(
        "loaded {} at resolution {}: {count} particles",
        scene.name, scene.resolution
    );
}

/// Updates `app` (with time standing still) until the scene [`SceneSettings`] names has loaded
/// or failed, for at most `timeout`; the error if it failed. Headless runs call this before
/// their first step, so the scene loads in step 0 whatever the asset server's timing.
pub fn wait_for_scene(app: &mut App, timeout: Duration) -> Result<(), String> {
    let strategy = app
        .world()
        .get_resource::<TimeUpdateStrategy>()
        .map(|s| match s {
            TimeUpdateStrategy::Automatic => TimeUpdateStrategy::Automatic,
            TimeUpdateStrategy::ManualInstant(i) => TimeUpdateStrategy::ManualInstant(*i),
            TimeUpdateStrategy::ManualDuration(d) => TimeUpdateStrategy::ManualDuration(*d),
            TimeUpdateStrategy::FixedTimesteps(n) => TimeUpdateStrategy::FixedTimesteps(*n),
        });
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::ZERO));
    let start = Instant::now();
    let outcome = loop {
        app.update();
        let wanted = app.world().resource::<SceneSettings>().scene.clone();
        let state = app.world().resource::<SceneFileState>();
        if state.settled(&wanted) {
            break match &state.error {
                Some(e) if state.source.as_ref() != Some(&wanted) => Err(e.clone()),
                _ => Ok(()),
            };
        }
        if start.elapsed() > timeout {
            break Err(format!("scene {wanted} did not load within {timeout:?}"));
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    match strategy {
        Some(s) => app.insert_resource(s),
        None => app.insert_resource(TimeUpdateStrategy::default()),
    };
    outcome
}
