//! The sandbox's mouse and keyboard mapping, through Bevy's input messages, and every fluid
//! toggle of the panel switched live.

mod common;

use bevy::input::ButtonState;
use bevy::prelude::*;
use common::*;
use flipbox::fluid::{FluidGrid, FluidInput, FluidSettings, ObstacleBody, SloshSettings};
use flipbox::input::SpawnSettings;
use flipbox::prelude::*;

fn obstacles(app: &mut App) -> Vec<(Entity, flipbox::sim::Obstacle)> {
    let world = app.world_mut();
    world
        .query::<(Entity, &ObstacleBody)>()
        .iter(world)
        .map(|(e, o)| (e, o.0))
        .collect()
}

fn scene_particles(kind: SceneKind) -> usize {
    builtin_scene(kind, None).positions.len()
}

#[test]
fn keys_pause_step_toggle_sloshing_remove_obstacles_reset_and_pick_scenes() {
    let mut app = controls_app(SceneKind::Tank, 40);
    run_steps(&mut app, 3, 20);
    let initial = builtin_scene(SceneKind::Tank, Some(40)).positions.len();

    tap(&mut app, KeyCode::Space);
    assert!(app.world().resource::<StepControl>().paused);
    let paused_at = steps(&app);
    for _ in 0..5 {
        app.update();
    }
    assert_eq!(steps(&app), paused_at, "stepped while paused");
    tap(&mut app, KeyCode::Period);
    assert_eq!(steps(&app), paused_at + 1, "`.` must run exactly one step");
    tap(&mut app, KeyCode::Space);
    assert!(!app.world().resource::<StepControl>().paused);
    let running_at = steps(&app);
    for _ in 0..3 {
        app.update();
    }
    assert_eq!(steps(&app), running_at + 3);

    tap(&mut app, KeyCode::KeyG);
    assert!(app.world().resource::<SloshSettings>().enabled);
    tap(&mut app, KeyCode::KeyG);
    assert!(!app.world().resource::<SloshSettings>().enabled);

    // L switches the look where the sandbox draws (headless, without drawing, it does nothing).
    tap(&mut app, KeyCode::KeyL);
    app.init_resource::<flipbox::render::RenderSettings>();
    let look = |app: &App| {
        app.world()
            .resource::<flipbox::render::RenderSettings>()
            .look
    };
    assert_eq!(look(&app), flipbox::render::Look::Particles);
    tap(&mut app, KeyCode::KeyL);
    assert_eq!(look(&app), flipbox::render::Look::Liquid);
    tap(&mut app, KeyCode::KeyL);
    assert_eq!(look(&app), flipbox::render::Look::Particles);

    assert_eq!(obstacles(&mut app).len(), 1);
    tap(&mut app, KeyCode::Delete);
    assert_eq!(obstacles(&mut app).len(), 0);
    // Removing with none left is harmless.
    tap(&mut app, KeyCode::Backspace);
    assert_eq!(obstacles(&mut app).len(), 0);

    // R reloads the scene: the obstacle is back and the particle count is the scene's.
    app.world_mut()
        .resource_mut::<FluidInput>()
        .spawns
        .push(flipbox::fluid::SpawnRequest {
            at: Vec2::new(2.0, 2.4),
            count: 200,
        });
    app.update();
    assert_eq!(particle_count(&mut app), initial + 200);
    tap(&mut app, KeyCode::KeyR);
    assert_eq!(particle_count(&mut app), initial);
    assert_eq!(obstacles(&mut app).len(), 1);

    // 1–4 pick the scenes, each at its own default resolution.
    for (digit, kind) in [
        (KeyCode::Digit3, SceneKind::ALL[2]),
        (KeyCode::Digit2, SceneKind::ALL[1]),
        (KeyCode::Digit1, SceneKind::ALL[0]),
    ] {
        tap(&mut app, digit);
        settle_scene(&mut app);
        let scene = app.world().resource::<SceneSettings>().clone();
        assert_eq!(scene.kind(), Some(kind));
        assert_eq!(particle_count(&mut app), scene_particles(kind), "{kind:?}");
        assert!(!last(&app).has_nan());
    }
}

#[test]
fn left_drag_moves_the_obstacle_with_the_cursor_and_release_stops_it() {
    let mut app = controls_app(SceneKind::Tank, 40);
    run_steps(&mut app, 5, 20);
    let (entity, start) = obstacles(&mut app)[0];

    // A press away from any obstacle grabs nothing.
    point(
        &mut app,
        Some(start.position + Vec2::new(start.radius * 3.0, 0.0)),
    );
    mouse(&mut app, MouseButton::Left, ButtonState::Pressed);
    app.update();
    assert_eq!(app.world().resource::<FluidInput>().dragged, None);
    mouse(&mut app, MouseButton::Left, ButtonState::Released);
    app.update();

    // Grab it and sweep the cursor 0.02 m a frame (1.2 m/s at 60 FPS) to the right.
    point(&mut app, Some(start.position));
    mouse(&mut app, MouseButton::Left, ButtonState::Pressed);
    app.update();
    assert_eq!(app.world().resource::<FluidInput>().dragged, Some(entity));
    let step = Vec2::new(0.02, 0.0);
    for k in 1..=30 {
        point(&mut app, Some(start.position + step * k as f32));
        app.update();
    }
    let moved = obstacles(&mut app)[0].1;
    assert!(
        moved.position.distance(start.position + step * 30.0) < 1e-3,
        "obstacle at {:?}",
        moved.position
    );
    assert!(
        (moved.velocity.x - 1.2).abs() < 0.05 && moved.velocity.y.abs() < 0.05,
        "obstacle velocity {:?}",
        moved.velocity
    );
    // The cursor leaving the tank view keeps the last target.
    point(&mut app, None);
    app.update();
    assert!(obstacles(&mut app)[0].1.position.distance(moved.position) < 1e-3);

    mouse(&mut app, MouseButton::Left, ButtonState::Released);
    app.update();
    assert_eq!(app.world().resource::<FluidInput>().dragged, None);
    app.update();
    let released = obstacles(&mut app)[0].1;
    for _ in 0..5 {
        app.update();
    }
    let later = obstacles(&mut app)[0].1;
    assert_eq!(later.velocity, Vec2::ZERO);
    assert_eq!(later.position, released.position);
    let d = last(&app);
    assert_eq!(d.leaks, 0);
    assert!(!d.has_nan());
}

#[test]
fn right_button_spawns_in_bursts_shift_right_erases_and_middle_adds_an_obstacle() {
    let mut app = controls_app(SceneKind::Tank, 40);
    run_steps(&mut app, 2, 10);
    app.insert_resource(SpawnSettings {
        count: 250,
        interval: 0.1,
        erase_radius: 0.2,
    });
    let air = Vec2::new(4.0, 2.2);
    let before = particle_count(&mut app);

    point(&mut app, Some(air));
    mouse(&mut app, MouseButton::Right, ButtonState::Pressed);
    app.update();
    assert_eq!(particle_count(&mut app), before + 250, "one burst on press");
    // Held for 0.25 s more: bursts every 0.1 s.
    for _ in 0..15 {
        app.update();
    }
    let held = particle_count(&mut app) - before;
    assert!(held == 500 || held == 750, "{held} particles after holding");
    mouse(&mut app, MouseButton::Right, ButtonState::Released);
    app.update();
    let after_release = particle_count(&mut app);
    for _ in 0..10 {
        app.update();
    }
    assert_eq!(
        particle_count(&mut app),
        after_release,
        "spawned after release"
    );

    // Shift + right erases under the cursor, where the new water is falling.
    let falling: Vec2 = {
        let (p, _) = particles(&mut app);
        p[p.len() - 1]
    };
    point(&mut app, Some(falling));
    key(&mut app, KeyCode::ShiftLeft, ButtonState::Pressed);
    mouse(&mut app, MouseButton::Right, ButtonState::Pressed);
    app.update();
    let (positions, _) = particles(&mut app);
    assert!(positions.len() < after_release, "nothing erased");
    mouse(&mut app, MouseButton::Right, ButtonState::Released);
    key(&mut app, KeyCode::ShiftLeft, ButtonState::Released);
    app.update();

    // The cursor outside the tank view: no buttons do anything.
    point(&mut app, None);
    let n = particle_count(&mut app);
    mouse(&mut app, MouseButton::Right, ButtonState::Pressed);
    mouse(&mut app, MouseButton::Middle, ButtonState::Pressed);
    app.update();
    mouse(&mut app, MouseButton::Right, ButtonState::Released);
    mouse(&mut app, MouseButton::Middle, ButtonState::Released);
    app.update();
    assert_eq!(particle_count(&mut app), n);
    assert_eq!(obstacles(&mut app).len(), 1);

    // Middle click adds an obstacle at the cursor.
    let at = Vec2::new(1.2, 2.4);
    point(&mut app, Some(at));
    mouse(&mut app, MouseButton::Middle, ButtonState::Pressed);
    app.update();
    mouse(&mut app, MouseButton::Middle, ButtonState::Released);
    app.update();
    let all = obstacles(&mut app);
    assert_eq!(all.len(), 2);
    assert!(all.iter().any(|(_, o)| o.position.distance(at) < 1e-3));
}

/// A panel control, as the change it makes.
type Toggle = fn(&mut FluidSettings);

#[test]
fn every_fluid_toggle_switched_live_keeps_the_water_finite_and_in_the_tank() {
    let mut app = app(SceneKind::Tank, 40, 60.0);
    run_steps(&mut app, 20, 100);
    let count = particle_count(&mut app);
    let tank = app.world().resource::<FluidGrid>().0.tank;
    let toggles: [(&str, Toggle); 14] = [
        ("fluid solve off", |s| s.fluid_solve = false),
        ("fluid solve on", |s| s.fluid_solve = true),
        ("Euler moves", |s| s.midpoint_advection = false),
        ("midpoint moves", |s| s.midpoint_advection = true),
        ("collisions off", |s| s.collisions = false),
        ("collisions on", |s| s.collisions = true),
        ("APIC", |s| s.apic = true),
        ("PIC/FLIP, pure FLIP", |s| {
            s.apic = false;
            s.flip_ratio = 1.0
        }),
        ("SOR, 3 iterations", |s| {
            s.use_sor = true;
            s.sor_iterations = 3;
            s.over_relaxation = 1.99
        }),
        ("PCG, tolerance 1e-6", |s| {
            s.use_sor = false;
            s.tolerance = 1e-6
        }),
        ("separation off", |s| s.separation_iterations = 0),
        ("drift compensation off", |s| s.drift_compensation = false),
        ("gravity 30", |s| s.gravity = 30.0),
        ("gravity 0", |s| s.gravity = 0.0),
    ];
    for (name, toggle) in toggles {
        toggle(&mut app.world_mut().resource_mut::<FluidSettings>());
        let at = steps(&app);
        run_steps(&mut app, at + 30, 100);
        let d = last(&app);
        assert!(!d.has_nan(), "{name}: NaN");
        assert!(d.max_speed < 50.0, "{name}: max speed {}", d.max_speed);
        assert_eq!(particle_count(&mut app), count, "{name}: particles lost");
        let (positions, _) = particles(&mut app);
        assert!(
            positions.iter().all(|&p| tank.contains(p)),
            "{name}: a particle left the tank"
        );
    }
    // Sloshing, switched abruptly, on top of it all.
    {
        let mut slosh = app.world_mut().resource_mut::<SloshSettings>();
        slosh.enabled = true;
        slosh.switch = true;
        slosh.tilt_degrees = 45.0;
        slosh.period = 0.2;
    }
    app.world_mut().resource_mut::<FluidSettings>().gravity = 9.81;
    let at = steps(&app);
    run_steps(&mut app, at + 60, 200);
    let d = last(&app);
    assert!(!d.has_nan() && d.max_speed < 50.0, "{d:?}");
    assert_eq!(particle_count(&mut app), count);
}
