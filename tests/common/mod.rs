//! Shared set-up for the headless App tests: `MinimalPlugins` + `FluidPlugin`, time driven by
//! `TimeUpdateStrategy::ManualDuration`.

#![allow(dead_code)]

use bevy::input::ButtonState;
use bevy::input::keyboard::{Key, KeyboardInput, NativeKey};
use bevy::input::mouse::MouseButtonInput;
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_egui::input::EguiWantsInput;
use flipbox::fluid::{
    FluidDiagnostics, Particle, Position, SceneSettings, SceneSource, SimClock, Velocity,
};
use flipbox::input::{PointerState, SandboxInputPlugin};
use flipbox::prelude::*;
use std::path::Path;
use std::time::Duration;

/// A headless app on the scene file at `path`, advancing `1/fps` seconds per `update()`; with
/// `watch`, edits to the file reload it.
pub fn app_on_file(path: &Path, fps: f64, watch: bool) -> App {
    let mut app = App::new();
    flipbox::scene_file::register_scene_dir(&mut app, path).expect("folder exists");
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin {
            watch_for_changes_override: Some(watch),
            ..default()
        },
        FluidPlugin::default(),
    ))
    .insert_resource(SceneSettings {
        scene: SceneSource::File(path.to_path_buf()),
        resolution: None,
    })
    .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
        1.0 / fps,
    )));
    app.finish();
    app.cleanup();
    flipbox::fluid::wait_for_scene(&mut app, Duration::from_secs(30)).expect("scene loads");
    app
}

/// A headless app on `scene` at `resolution`, advancing `1/fps` seconds per `update()`.
pub fn app(scene: SceneKind, resolution: u32, fps: f64) -> App {
    app_with(scene, resolution, fps, |_| {})
}

/// [`app`] with more plugins or resources added by `setup` before it starts.
pub fn app_with(scene: SceneKind, resolution: u32, fps: f64, setup: impl FnOnce(&mut App)) -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, FluidPlugin::default()));
    setup(&mut app);
    app.insert_resource(SceneSettings::builtin(scene, Some(resolution)))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / fps,
        )));
    app.finish();
    app.cleanup();
    // The scene file arrives through the asset server while time stands still.
    flipbox::fluid::wait_for_scene(&mut app, Duration::from_secs(30)).expect("scene loads");
    app
}

/// Updates until the scene [`SceneSettings`] names has arrived, then once more to build it.
pub fn settle_scene(app: &mut App) {
    flipbox::fluid::wait_for_scene(app, Duration::from_secs(30)).expect("scene loads");
    app.update();
}

/// Fixed steps taken so far.
pub fn steps(app: &App) -> u64 {
    app.world().resource::<SimClock>().steps
}

/// Updates until `n` fixed steps have run (at most `limit` updates).
pub fn run_steps(app: &mut App, n: u64, limit: usize) {
    for _ in 0..limit {
        if steps(app) >= n {
            break;
        }
        app.update();
    }
}

/// The last step's diagnostics.
pub fn last(app: &App) -> flipbox::sim::StepDiagnostics {
    app.world().resource::<FluidDiagnostics>().last
}

/// Particle positions and velocities, in table order.
pub fn particles(app: &mut App) -> (Vec<Vec2>, Vec<Vec2>) {
    let world = app.world_mut();
    let mut q = world.query_filtered::<(&Position, &Velocity), With<Particle>>();
    q.iter(world).map(|(p, v)| (p.0, v.0)).unzip()
}

/// Hash of every particle's state bits.
pub fn hash(app: &mut App) -> u64 {
    let (p, v) = particles(app);
    flipbox::sim::state_hash(&p, &v)
}

/// Number of particle entities.
pub fn particle_count(app: &mut App) -> usize {
    let world = app.world_mut();
    world
        .query_filtered::<(), With<Particle>>()
        .iter(world)
        .count()
}

/// A headless app with Bevy's input plugin and the sandbox's input systems; egui wants nothing.
pub fn controls_app(scene: SceneKind, resolution: u32) -> App {
    app_with(scene, resolution, 60.0, |app| {
        app.add_plugins((bevy::input::InputPlugin, SandboxInputPlugin))
            .init_resource::<EguiWantsInput>();
    })
}

pub fn key(app: &mut App, key_code: KeyCode, state: ButtonState) {
    app.world_mut().write_message(KeyboardInput {
        key_code,
        logical_key: Key::Unidentified(NativeKey::Unidentified),
        state,
        text: None,
        repeat: false,
        window: Entity::PLACEHOLDER,
    });
}

/// Press in one frame, release in the next.
pub fn tap(app: &mut App, key_code: KeyCode) {
    key(app, key_code, ButtonState::Pressed);
    app.update();
    key(app, key_code, ButtonState::Released);
    app.update();
}

pub fn mouse(app: &mut App, button: MouseButton, state: ButtonState) {
    app.world_mut().write_message(MouseButtonInput {
        button,
        state,
        window: Entity::PLACEHOLDER,
    });
}

/// Puts the cursor at `at` (sim metres), as the cursor tracking does over the tank view.
pub fn point(app: &mut App, at: Option<Vec2>) {
    app.world_mut().resource_mut::<PointerState>().world = at;
}

/// The built-in scene `kind` built by the core at `resolution` (the file's own when `None`).
pub fn builtin_scene(kind: SceneKind, resolution: Option<u32>) -> flipbox::sim::Scene {
    flipbox::scene_file::builtin_spec(kind)
        .expect("built-in scene parses")
        .build(resolution)
        .expect("built-in scene builds")
}
