//! Input, pause and step, spawning and erasing, sloshing, live settings changes.

mod common;

use bevy::prelude::*;
use common::*;
use flipbox::fluid::{
    ActiveParams, EraseRequest, FluidInput, FluidMessages, FluidSettings, ObstacleBody,
    SceneSettings, SloshSettings, SpawnRequest, StepControl,
};
use flipbox::prelude::*;

fn obstacle(app: &mut App) -> (Entity, flipbox::sim::Obstacle) {
    let world = app.world_mut();
    let (e, o) = world
        .query::<(Entity, &ObstacleBody)>()
        .iter(world)
        .next()
        .unwrap();
    (e, o.0)
}

#[test]
fn dragging_the_obstacle_at_10_m_per_s_moves_water_without_leaks() {
    let mut app = app(SceneKind::Tank, 50, 60.0);
    run_steps(&mut app, 30, 100);
    // The same scene left alone, for comparison.
    let mut control = common::app(SceneKind::Tank, 50, 60.0);
    run_steps(&mut control, 30, 100);
    let (entity, start) = obstacle(&mut app);
    let mut target = Vec2::new(0.5, 0.8);
    // Put it down at the start of the sweep (dragging it there in one step would teleport it
    // through the water, which the leak detector rightly counts).
    app.world_mut()
        .get_mut::<ObstacleBody>(entity)
        .unwrap()
        .0
        .position = target;
    {
        let mut input = app.world_mut().resource_mut::<FluidInput>();
        input.dragged = Some(entity);
        input.drag_target = Some(target);
    }
    app.update();
    control.update();
    // Sweep through the water at 10 m/s (1/6 m per 1/60 s frame).
    for _ in 0..18 {
        target.x += 10.0 / 60.0;
        app.world_mut().resource_mut::<FluidInput>().drag_target = Some(target);
        app.update();
        control.update();
        let d = last(&app);
        assert_eq!(
            d.leaks, 0,
            "step {}: a particle ended inside the obstacle or outside",
            d.step
        );
        assert!(!d.has_nan());
    }
    let (_, moved) = obstacle(&mut app);
    assert!(
        (moved.velocity.x - 10.0).abs() < 0.5,
        "obstacle velocity {}",
        moved.velocity
    );
    assert!(
        moved.position.distance(start.position) > 0.5 && moved.position.x > 3.0,
        "obstacle at {}",
        moved.position
    );
    assert!(
        last(&app).kinetic_energy > 1.5 * last(&control).kinetic_energy,
        "the water did not move: KE {} J/m, undisturbed {}",
        last(&app).kinetic_energy,
        last(&control).kinetic_energy
    );
    // Release: the obstacle stops.
    {
        let mut input = app.world_mut().resource_mut::<FluidInput>();
        input.dragged = None;
        input.drag_target = None;
    }
    app.update();
    assert_eq!(obstacle(&mut app).1.velocity, Vec2::ZERO);
}

#[test]
fn right_click_spawns_exactly_the_count_and_erase_clears_the_cursor() {
    let mut app = app(SceneKind::Tank, 40, 60.0);
    run_steps(&mut app, 2, 10);
    let before = particle_count(&mut app);
    let at = Vec2::new(4.0, 2.2);
    app.world_mut()
        .resource_mut::<FluidInput>()
        .spawns
        .push(SpawnRequest { at, count: 321 });
    app.update();
    assert_eq!(particle_count(&mut app), before + 321);
    app.world_mut()
        .resource_mut::<FluidInput>()
        .erases
        .push(EraseRequest { at, radius: 0.2 });
    app.update();
    let (positions, _) = particles(&mut app);
    assert!(
        positions.iter().all(|p| p.distance(at) > 0.2 - 0.05),
        "particles left under the cursor"
    );
    assert!(particle_count(&mut app) < before + 321);

    // A request outside the tank (or at NaN) is refused with a message, not squeezed in.
    let inside = particle_count(&mut app);
    for at in [Vec2::new(-1.5, 0.9), Vec2::new(4.0, 99.0), Vec2::NAN] {
        app.world_mut()
            .resource_mut::<FluidInput>()
            .spawns
            .push(SpawnRequest { at, count: 50 });
    }
    app.update();
    assert_eq!(particle_count(&mut app), inside);
    let refused = app
        .world()
        .resource::<FluidMessages>()
        .recent
        .iter()
        .filter(|m| m.contains("outside the tank"))
        .count();
    assert_eq!(refused, 3);
}

#[test]
fn spawns_beyond_the_cap_are_refused_with_a_message() {
    let mut app = app(SceneKind::Still, 30, 60.0);
    run_steps(&mut app, 1, 10);
    let count = particle_count(&mut app);
    app.world_mut()
        .resource_mut::<FluidSettings>()
        .max_particles = count + 100;
    app.world_mut()
        .resource_mut::<FluidInput>()
        .spawns
        .push(SpawnRequest {
            at: Vec2::new(1.0, 0.8),
            count: 300,
        });
    app.update();
    assert_eq!(particle_count(&mut app), count);
    let messages = &app.world().resource::<FluidMessages>().recent;
    assert!(
        messages.iter().any(|m| m.contains("refused")),
        "{messages:?}"
    );
    app.world_mut()
        .resource_mut::<FluidInput>()
        .spawns
        .push(SpawnRequest {
            at: Vec2::new(1.0, 0.8),
            count: 100,
        });
    app.update();
    assert_eq!(particle_count(&mut app), count + 100);
}

#[test]
fn sloshing_alternates_gravity_and_moves_the_water_and_settles_when_off() {
    let mut app = app(SceneKind::Slosh, 30, 60.0);
    app.update();
    assert!(
        app.world().resource::<SloshSettings>().enabled,
        "the slosh scene switches sloshing on"
    );
    let centre = |app: &mut App| {
        let (p, _) = particles(app);
        p.iter().map(|p| p.x).sum::<f32>() / p.len() as f32
    };
    let mut gx = Vec::new();
    let mut cx = Vec::new();
    let mut sloshing_rms = 0.0f32;
    for _ in 0..(4 * 60) {
        app.update();
        gx.push(app.world().resource::<ActiveParams>().0.gravity.x);
        cx.push(centre(&mut app));
        sloshing_rms = sloshing_rms.max(last(&app).rms_speed);
    }
    // Period 2 s: gravity tilts one way in the first half period and the other way in the second.
    assert!(
        gx[30] > 0.5 && gx[90] < -0.5,
        "gravity x at 0.5 s {} and 1.5 s {}",
        gx[30],
        gx[90]
    );
    let (lo, hi) = cx
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &c| (a.min(c), b.max(c)));
    assert!(hi - lo > 0.01, "centre of mass only moved {} m", hi - lo);
    app.world_mut().resource_mut::<SloshSettings>().enabled = false;
    // The scene's APIC barely damps the wave (as real water in a 1 m tank would not), so it
    // does not stop within seconds; it must die away, not keep being driven. At res 30 the
    // twelfth second keeps 60% of the first's RMS speed (since the fill reaches the right
    // wall, 2026-12-22); still driven, it would stay at the sloshing level.
    let mut settling = Vec::new();
    for _ in 0..(12 * 60) {
        app.update();
        settling.push(last(&app).rms_speed);
    }
    assert_eq!(app.world().resource::<ActiveParams>().0.gravity.x, 0.0);
    let second = |k: usize| settling[k * 60..(k + 1) * 60].iter().sum::<f32>() / 60.0;
    let (first, final_) = (second(0), second(11));
    assert!(
        final_ < 0.7 * first && final_ < 0.5 * sloshing_rms,
        "RMS speed {first} m/s in the first second after sloshing stopped, {final_} m/s in the \
         twelfth (at most {sloshing_rms} m/s while sloshing)"
    );
}

#[test]
fn paused_nothing_changes_and_a_step_request_runs_exactly_one_step() {
    let mut app = app(SceneKind::DamBreak, 30, 60.0);
    run_steps(&mut app, 10, 100);
    app.world_mut().resource_mut::<StepControl>().paused = true;
    let (n, h) = (steps(&app), hash(&mut app));
    for _ in 0..10 {
        app.update();
    }
    assert_eq!((steps(&app), hash(&mut app)), (n, h));
    app.world_mut().resource_mut::<StepControl>().step_requests = 1;
    for _ in 0..5 {
        app.update();
    }
    assert_eq!(steps(&app), n + 1);
    assert_ne!(hash(&mut app), h);
}

#[test]
fn settings_changes_rebuild_cleanly_and_out_of_range_values_are_clamped() {
    let mut app = app(SceneKind::Tank, 40, 60.0);
    run_steps(&mut app, 5, 50);
    let expected = |kind, res| builtin_scene(kind, Some(res)).positions.len();
    app.world_mut().resource_mut::<SceneSettings>().resolution = Some(60);
    app.update();
    assert_eq!(particle_count(&mut app), expected(SceneKind::Tank, 60));
    {
        let mut s = app.world_mut().resource_mut::<FluidSettings>();
        s.use_sor = true;
        s.sor_iterations = 20;
        s.flip_ratio = 5.0;
        s.tolerance = -1.0;
        s.separation_iterations = 1000;
    }
    for _ in 0..5 {
        app.update();
    }
    let params = app.world().resource::<ActiveParams>().0.clone();
    assert_eq!(params.flip_ratio, 1.0);
    assert_eq!(params.separation_iterations, 100);
    assert!(params.validate().is_ok());
    assert!(
        app.world()
            .resource::<FluidMessages>()
            .recent
            .iter()
            .any(|m| m.contains("flip ratio"))
    );
    *app.world_mut().resource_mut::<SceneSettings>() =
        SceneSettings::builtin(SceneKind::DamBreak, Some(100_000));
    settle_scene(&mut app);
    assert_eq!(
        app.world().resource::<SceneSettings>().resolution,
        Some(800)
    );
    assert_eq!(particle_count(&mut app), expected(SceneKind::DamBreak, 800));
    *app.world_mut().resource_mut::<SceneSettings>() =
        SceneSettings::builtin(SceneKind::Still, Some(30));
    settle_scene(&mut app);
    assert_eq!(particle_count(&mut app), expected(SceneKind::Still, 30));
    let world = app.world_mut();
    assert_eq!(world.query::<&ObstacleBody>().iter(world).count(), 0);
    assert!(!last(&app).has_nan());
}
