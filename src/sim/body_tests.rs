//! Scenario tests of walls and free bodies: Archimedes, a sinking body, and walls that hold water.

use super::physics_tests::scene;
use super::*;
use glam::Vec2;

fn run(sim: &mut Simulation, seconds: f32) -> Vec<StepDiagnostics> {
    let steps = (seconds * 60.0).round() as usize;
    (0..steps).map(|_| *sim.step(1.0 / 60.0)).collect()
}

/// Mean and RMS of the body centre's height above the water line beside it, over `from..to` s.
fn offset(history: &[StepDiagnostics], from: f64, to: f64) -> (f32, f32) {
    let d: Vec<f32> = history
        .iter()
        .filter(|d| d.t >= from && d.t <= to)
        .map(|d| {
            let b = d.body.expect("a free body");
            b.centre.y - b.waterline
        })
        .collect();
    let n = d.len() as f32;
    let mean = d.iter().sum::<f32>() / n;
    (mean, (d.iter().map(|x| x * x).sum::<f32>() / n).sqrt())
}

#[test]
fn half_density_disk_floats_with_its_centre_on_the_water_line() {
    // The float scene at its own resolution: 2D Archimedes, submerged area = ½·πR².
    let mut sim = scene(SceneKind::Float, 50);
    let r = sim.obstacles[0].radius;
    let history = run(&mut sim, 8.0);
    let (mean, rms) = offset(&history, 6.0, 8.0);
    assert!(mean.abs() <= 0.15 * r, "mean offset {mean} m (R = {r})");
    assert!(rms <= 0.15 * r, "RMS offset {rms} m: still bobbing");
    assert!(history.iter().all(|d| d.leaks == 0 && !d.has_nan()));
}

#[test]
fn dense_disk_sinks_to_the_floor_and_stays_there() {
    let mut sim = scene(SceneKind::Float, 40);
    sim.obstacles[0].kind = BodyKind::Free { density: 3000.0 };
    let r = sim.obstacles[0].radius;
    let history = run(&mut sim, 5.0);
    for d in history.iter().filter(|d| d.t >= 3.0) {
        let y = d.body.unwrap().centre.y;
        assert!(
            (y - r).abs() < 0.02 * r,
            "t = {:.2}: centre {y} m above the floor",
            d.t
        );
    }
    let leaks: Vec<_> = history
        .iter()
        .filter(|d| d.leaks > 0)
        .map(|d| (d.step, d.leaks, d.tunnelled))
        .collect();
    assert!(leaks.is_empty(), "{leaks:?}");
}

#[test]
fn painted_wall_holds_a_dam_break_back() {
    // A wall one cell thick across the dam-break tank, floor to ceiling, 0.3 m right of the
    // column: the surge hits it at about 3 m/s and runs up it.
    let mut sim = scene(SceneKind::DamBreak, 40);
    let h = sim.state.grid.cell_size;
    let x = h + 1.3;
    sim.state
        .walls
        .fill_box(Vec2::new(x, 0.0), Vec2::new(x + h, 3.0), true);
    assert_eq!(sim.state.walls.count, 40);
    let history = run(&mut sim, 3.0);
    let beyond = sim.positions.iter().filter(|p| p.x > x).count();
    assert_eq!(beyond, 0, "{beyond} particles got past the wall");
    assert!(history.iter().all(|d| d.leaks == 0), "leaks counted");
    let (lo, hi) = history.iter().fold((f32::MAX, f32::MIN), |(a, b), d| {
        (a.min(d.volume_ratio), b.max(d.volume_ratio))
    });
    assert!(lo > 0.97 && hi < 1.03, "volume {lo}..{hi}");
}

#[test]
fn particle_shot_through_a_wall_is_stopped_or_with_collisions_off_counted_as_tunnelling() {
    for collisions in [true, false] {
        let mut sim = scene(SceneKind::Still, 40);
        let h = sim.state.grid.cell_size;
        // A wall one cell thick at x = 1.0 m (interior), floor to lid.
        let x = h + 1.0;
        sim.state
            .walls
            .fill_box(Vec2::new(x, 0.0), Vec2::new(x + h, 3.0), true);
        sim.params.collisions = collisions;
        sim.params.max_substeps = 1;
        // The water right of the wall goes, so that the particle lands somewhere empty.
        let keep: Vec<bool> = sim.positions.iter().map(|p| p.x < x).collect();
        let mut it = keep.iter();
        sim.positions.retain(|_| *it.next().unwrap());
        let mut it = keep.iter();
        sim.velocities.retain(|_| *it.next().unwrap());
        sim.affine.truncate(sim.positions.len());
        // The particle nearest the wall, at the surface, shot 3 cells right in one step.
        let k = (0..sim.positions.len())
            .max_by(|&a, &b| {
                let key = |p: Vec2| p.x + p.y;
                key(sim.positions[a]).total_cmp(&key(sim.positions[b]))
            })
            .unwrap();
        sim.velocities[k] = Vec2::new(3.0 * h * 60.0, 0.0);
        let d = *sim.step(1.0 / 60.0);
        let past = sim.positions.iter().filter(|p| p.x > x + h).count();
        if collisions {
            assert_eq!(past, 0, "the wall let it through");
            assert_eq!(d.tunnelled, 0);
        } else {
            assert!(past >= 1, "it never reached the far side");
            assert!(d.tunnelled >= 1, "nothing counted: {d:?}");
        }
    }
}

#[test]
fn particle_buried_in_a_thick_wall_is_counted_as_unresolved() {
    let mut sim = scene(SceneKind::Still, 40);
    let h = sim.state.grid.cell_size;
    // A 10-cell block over part of the water: its inner particles are beyond the search.
    sim.state
        .walls
        .fill_box(Vec2::new(0.5, h), Vec2::new(0.5 + 10.0 * h, 0.3), true);
    let d = *sim.step(1.0 / 60.0);
    assert!(d.leaks > 0, "{d:?}");
}
