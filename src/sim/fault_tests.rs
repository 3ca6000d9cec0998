//! The detectors fire: each test injects the fault a detector exists for and checks that the
//! step counts it, although the collision stage repairs what it can before anything else looks.
//! (The tests that the same counts stay at zero in normal runs live beside the scenarios in
//! `physics_tests` and the stability matrix.)

use super::physics_tests::scene;
use super::*;
use glam::Vec2;

fn total(history: &[StepDiagnostics], f: impl Fn(&StepDiagnostics) -> usize) -> usize {
    history.iter().map(f).sum()
}

#[test]
fn collisions_switched_off_leave_water_inside_the_obstacle_and_it_is_counted() {
    let mut sim = scene(SceneKind::Tank, 40);
    sim.params.collisions = false;
    // Into the water block, which fills the lower left of the tank.
    sim.obstacles[0].position = Vec2::new(1.0, 0.8);
    let history: Vec<_> = (0..10).map(|_| *sim.step(1.0 / 60.0)).collect();
    let o = sim.obstacles[0];
    let inside = sim
        .positions
        .iter()
        .filter(|p| p.distance(o.position) < o.radius)
        .count();
    assert!(inside > 0, "the fault did not happen: no particle inside");
    let leaks = total(&history, |d| d.leaks);
    assert!(leaks >= inside, "{leaks} leaks counted, {inside} inside");
}

#[test]
fn obstacle_pinned_into_a_corner_full_of_water_is_counted() {
    let mut sim = scene(SceneKind::Still, 40);
    // A big obstacle dragged hard into the bottom-left corner of the water and held there.
    let h = sim.state.grid.cell_size;
    sim.obstacles = vec![Obstacle {
        position: Vec2::new(0.35 + h, 0.35 + h),
        velocity: Vec2::new(-30.0, -30.0),
        radius: 0.3,
        kind: BodyKind::Draggable,
    }];
    let history: Vec<_> = (0..20)
        .map(|_| {
            sim.obstacles[0].velocity = Vec2::new(-30.0, -30.0);
            *sim.step(1.0 / 60.0)
        })
        .collect();
    let leaks = total(&history, |d| d.leaks);
    assert!(leaks > 0, "no leak counted while the corner was squeezed");
}

#[test]
fn two_overlapping_obstacles_pressed_into_the_floor_are_counted() {
    // Two disks overlapping into a figure eight, placed in the water: the lens they share is
    // resolved by the two collision passes (the push-outs converge on the notches), so nothing
    // leaks ...
    let mut sim = scene(SceneKind::Still, 40);
    sim.obstacles = vec![
        Obstacle::at_rest(Vec2::new(0.7, 0.3), 0.2),
        Obstacle::at_rest(Vec2::new(0.8, 0.3), 0.2),
    ];
    let calm: Vec<_> = (0..5).map(|_| *sim.step(1.0 / 60.0)).collect();
    assert_eq!(total(&calm, |d| d.leaks), 0);
    // ... but pressed on into the floor, the pocket under the notch has no way out, and the
    // water squeezed into it is counted.
    let pressed: Vec<_> = (0..20)
        .map(|_| {
            for o in &mut sim.obstacles {
                o.velocity = Vec2::new(0.0, -3.0);
            }
            *sim.step(1.0 / 60.0)
        })
        .collect();
    assert!(
        total(&pressed, |d| d.leaks) > 0,
        "no leak counted under the pressed obstacles"
    );
    let inside_second = sim
        .positions
        .iter()
        .filter(|p| p.distance(sim.obstacles[1].position) < sim.obstacles[1].radius)
        .count();
    let last = pressed.last().unwrap();
    assert!(
        last.leaks >= inside_second,
        "{inside_second} inside the second obstacle, {} counted",
        last.leaks
    );
}

#[test]
fn obstacle_jumping_across_water_in_one_step_counts_tunnelling() {
    let mut sim = scene(SceneKind::Still, 40);
    // No sub-stepping: a 0.1 m disk crosses 1.5 m of water in one 1/60 s step, far beyond
    // the cells a step may move, and jumps over the particles in its path.
    sim.params.max_substeps = 1;
    sim.obstacles = vec![Obstacle {
        position: Vec2::new(0.2, 0.3),
        velocity: Vec2::new(90.0, 0.0),
        radius: 0.1,
        kind: BodyKind::Draggable,
    }];
    let d = *sim.step(1.0 / 60.0);
    assert!(d.tunnelled > 0, "nothing tunnelled: {d:?}");
    assert!(d.leaks >= d.tunnelled);
}

#[test]
fn particle_shot_into_the_floor_is_counted_before_the_wall_clamps_it() {
    let mut sim = scene(SceneKind::Still, 40);
    sim.params.max_substeps = 1;
    let k = sim
        .positions
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.y.total_cmp(&b.1.y))
        .map(|(k, _)| k)
        .unwrap();
    sim.velocities[k] = Vec2::new(0.0, -600.0);
    sim.affine[k] = glam::Mat2::ZERO;
    let d = *sim.step(1.0 / 60.0);
    assert!(d.leaks >= 1, "{d:?}");
    // The clamp still put it back: the repair happened, and was counted.
    assert!(sim.positions.iter().all(|p| sim.state.tank.contains(*p)));
}

#[test]
fn nan_written_into_one_particle_is_counted_and_removed() {
    let mut sim = scene(SceneKind::Still, 30);
    let n = sim.positions.len();
    sim.positions[17] = Vec2::new(f32::NAN, 0.4);
    let d = *sim.step(1.0 / 60.0);
    assert_eq!(d.non_finite, 1);
    assert!(d.has_nan(), "a removed NaN must still show as a fault");
    assert_eq!(sim.positions.len(), n - 1);
    assert!(sim.positions.iter().all(|p| p.is_finite()));
    assert!(sim.velocities.iter().all(|v| v.is_finite()));
    // The next step is clean again.
    let d = *sim.step(1.0 / 60.0);
    assert_eq!(d.non_finite, 0);
    assert!(!d.has_nan());
}

#[test]
fn infinite_velocity_is_counted_and_removed() {
    let mut sim = scene(SceneKind::Still, 30);
    let n = sim.positions.len();
    sim.velocities[3] = Vec2::new(f32::INFINITY, 0.0);
    let d = *sim.step(1.0 / 60.0);
    assert_eq!(d.non_finite, 1);
    assert_eq!(sim.positions.len(), n - 1);
    assert!(d.kinetic_energy.is_finite());
}
