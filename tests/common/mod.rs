//! Shared set-up for the headless App tests: `MinimalPlugins` + `FluidPlugin`, time driven by
//! `TimeUpdateStrategy::ManualDuration`.

#![allow(dead_code)]

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use flipbox::fluid::{FluidDiagnostics, Particle, Position, SceneSettings, SimClock, Velocity};
use flipbox::prelude::*;
use std::time::Duration;

/// A headless app on `scene` at `resolution`, advancing `1/fps` seconds per `update()`.
pub fn app(scene: SceneKind, resolution: u32, fps: f64) -> App {
    app_with(scene, resolution, fps, |_| {})
}

/// [`app`] with more plugins or resources added by `setup` before it starts.
pub fn app_with(scene: SceneKind, resolution: u32, fps: f64, setup: impl FnOnce(&mut App)) -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, FluidPlugin::default()));
    setup(&mut app);
    app.insert_resource(SceneSettings { scene, resolution })
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(
            1.0 / fps,
        )));
    app.finish();
    app.cleanup();
    // The first update has zero delta: it only starts the clocks.
    app.update();
    app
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
