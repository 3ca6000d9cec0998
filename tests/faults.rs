//! The detectors fire through the ECS pipeline the sandbox runs: faults injected into the
//! entities are counted in `FluidDiagnostics`, and NaN particles are despawned, not parked.

mod common;

use bevy::prelude::*;
use common::*;
use flipbox::fluid::{
    FluidDiagnostics, FluidMessages, FluidSettings, ObstacleBody, Particle, Position,
};
use flipbox::prelude::*;

#[test]
fn nan_written_into_a_particle_entity_is_counted_despawned_and_reported() {
    let mut app = app(SceneKind::Still, 30, 60.0);
    run_steps(&mut app, 3, 20);
    let before = particle_count(&mut app);
    {
        let world = app.world_mut();
        let mut q = world.query_filtered::<&mut Position, With<Particle>>();
        q.iter_mut(world).nth(7).unwrap().0.y = f32::NAN;
    }
    let step = steps(&app);
    run_steps(&mut app, step + 1, 5);
    let d = last(&app);
    assert_eq!(d.non_finite, 1, "{d:?}");
    assert_eq!(particle_count(&mut app), before - 1);
    let (p, v) = particles(&mut app);
    assert!(p.iter().chain(&v).all(|x| x.is_finite()));
    assert_eq!(
        app.world().resource::<FluidDiagnostics>().total_non_finite,
        1
    );
    let messages = &app.world().resource::<FluidMessages>().recent;
    assert!(
        messages.iter().any(|m| m.contains("NaN")),
        "no message: {messages:?}"
    );
    // The rest of the water carries on normally.
    let step = steps(&app);
    run_steps(&mut app, step + 10, 20);
    assert_eq!(last(&app).non_finite, 0);
    assert!(!last(&app).has_nan());
}

#[test]
fn collisions_switched_off_in_the_panel_show_as_leaks() {
    let mut app = app_with(SceneKind::Tank, 40, 60.0, |app| {
        app.insert_resource(FluidSettings {
            collisions: false,
            ..default()
        });
    });
    run_steps(&mut app, 2, 10);
    {
        let world = app.world_mut();
        let mut q = world.query::<&mut ObstacleBody>();
        q.iter_mut(world).next().unwrap().0.position = Vec2::new(1.0, 0.8);
    }
    let step = steps(&app);
    run_steps(&mut app, step + 10, 30);
    let total = app.world().resource::<FluidDiagnostics>().total_leaks;
    assert!(total > 0, "no leak counted with collisions off");
    assert!(last(&app).leaks > 0, "the obstacle keeps water inside");
}

#[test]
fn normal_tank_run_counts_no_leaks_and_no_nan() {
    let mut app = app(SceneKind::Tank, 50, 60.0);
    run_steps(&mut app, 240, 400);
    let d = app.world().resource::<FluidDiagnostics>();
    assert_eq!((d.total_leaks, d.total_non_finite), (0, 0));
}
