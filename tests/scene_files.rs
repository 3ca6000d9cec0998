//! Scene files in a running app: an edit on disk reloads the scene, a broken edit keeps the last
//! good one running, saving writes a file that loads back to the same set-up without ever
//! replacing a file unasked, and a snapshot resumes bit for bit.

mod binary;
mod common;

use bevy::prelude::*;
use binary::scratch;
use common::*;
use flipbox::fluid::{
    FluidGrid, FluidInput, ObstacleBody, SaveOutcome, SaveRequest, SceneFileState, WallEdit,
};
use flipbox::prelude::*;
use flipbox::sim::BodyKind;
use std::path::Path;
use std::time::{Duration, Instant};

fn still_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/still.ron"))
        .unwrap()
}

/// Updates (in real time, for the file watcher) until `done`, for at most 20 s.
fn update_until(app: &mut App, mut done: impl FnMut(&mut App) -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(20) {
        app.update();
        if done(app) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

fn save(app: &mut App, path: &Path, snapshot: bool, overwrite: bool) {
    app.world_mut().write_message(SaveRequest {
        path: path.to_path_buf(),
        snapshot,
        overwrite,
    });
    app.update();
}

fn walls(app: &App) -> Vec<bool> {
    app.world().resource::<FluidGrid>().0.walls.cells.clone()
}

fn bodies(app: &mut App) -> Vec<flipbox::sim::Obstacle> {
    let world = app.world_mut();
    world
        .query::<&ObstacleBody>()
        .iter(world)
        .map(|o| o.0)
        .collect()
}

#[test]
fn an_edited_scene_file_reloads_and_a_broken_edit_keeps_the_last_good_scene() {
    let path = scratch("live.ron");
    std::fs::write(&path, still_text()).unwrap();
    let mut app = app_on_file(&path, 60.0, true);
    run_steps(&mut app, 3, 50);
    let full = particle_count(&mut app);
    assert!(full > 1000);
    // Half the water: saved over the file, as an editor does.
    std::fs::write(
        &path,
        still_text().replace("max: (2.0, 0.5)", "max: (2.0, 0.25)"),
    )
    .unwrap();
    assert!(
        update_until(&mut app, |a| particle_count(a) < full * 6 / 10),
        "the edit was not picked up"
    );
    let half = particle_count(&mut app);
    // A broken edit: refused with its place in the file, and the scene runs on.
    std::fs::write(
        &path,
        still_text().replace("resolution: 50", "resolution: fifty"),
    )
    .unwrap();
    assert!(
        update_until(&mut app, |a| a
            .world()
            .resource::<SceneFileState>()
            .error
            .is_some()),
        "the broken edit was not reported"
    );
    let error = app
        .world()
        .resource::<SceneFileState>()
        .error
        .clone()
        .unwrap();
    assert!(error.contains("live.ron:5:17"), "{error}");
    let before = steps(&app);
    for _ in 0..10 {
        app.update();
    }
    assert_eq!(particle_count(&mut app), half);
    assert!(steps(&app) >= before + 10, "the simulation stopped");
}

#[test]
fn a_saved_scene_loads_back_with_its_walls_and_bodies_and_is_never_overwritten_unasked() {
    let mut app = app(SceneKind::Still, 40, 60.0);
    run_steps(&mut app, 2, 50);
    {
        let mut input = app.world_mut().resource_mut::<FluidInput>();
        input.wall_edits.push(WallEdit::Box {
            a: Vec2::new(0.6, 0.05),
            b: Vec2::new(0.7, 0.8),
            solid: true,
        });
        input.add_bodies.push(flipbox::fluid::BodyRequest {
            at: Vec2::new(1.5, 0.8),
            radius: 0.08,
            density: 700.0,
        });
    }
    // Panel settings the file carries: the separation distance, and obstacles cutting faces.
    {
        let mut settings = app
            .world_mut()
            .resource_mut::<flipbox::fluid::FluidSettings>();
        settings.separation_distance = 0.85;
        settings.cut_solid_faces = true;
    }
    run_steps(&mut app, 10, 50);
    let path = scratch("saved.ron");
    let _ = std::fs::remove_file(&path);
    save(&mut app, &path, false, false);
    assert_eq!(
        app.world().resource::<SaveOutcome>().last,
        Some(Ok(path.clone()))
    );
    let saved_walls = walls(&app);
    assert!(saved_walls.iter().filter(|&&w| w).count() > 20);
    let saved_bodies = bodies(&mut app);

    let mut back = app_on_file(&path, 60.0, false);
    // As saved, before any step: the file's body is where the body was, moving as it moved.
    let spec = back
        .world()
        .resource::<SceneFileState>()
        .spec
        .clone()
        .unwrap();
    let h = 1.0 / 40.0;
    assert_eq!(spec.bodies.len(), 1);
    assert_eq!(spec.bodies[0].kind, BodyKind::Free { density: 700.0 });
    assert_eq!(spec.bodies[0].radius, 0.08);
    assert!((spec.bodies[0].centre + h).distance(saved_bodies[0].position) < 1e-6);
    assert_eq!(spec.bodies[0].velocity, saved_bodies[0].velocity);
    assert_eq!(spec.separation_distance, 0.85);
    assert!(spec.cut_solid_faces);
    run_steps(&mut back, 1, 50);
    let loaded = back.world().resource::<flipbox::fluid::FluidSettings>();
    assert_eq!(loaded.separation_distance, 0.85);
    assert!(loaded.cut_solid_faces);
    assert_eq!(walls(&back), saved_walls);
    assert_eq!(bodies(&mut back).len(), 1);

    // Saving again under the same name is refused and leaves the file alone.
    let before = std::fs::read(&path).unwrap();
    run_steps(&mut app, 20, 50);
    save(&mut app, &path, false, false);
    assert!(matches!(
        app.world().resource::<SaveOutcome>().last,
        Some(Err(flipbox::scene_file::save::SaveError::Exists(_)))
    ));
    assert_eq!(std::fs::read(&path).unwrap(), before);
    // Confirmed, it is replaced.
    save(&mut app, &path, false, true);
    assert_ne!(std::fs::read(&path).unwrap(), before);
}

#[test]
fn a_snapshot_resumes_the_session_bit_for_bit() {
    let mut app = app(SceneKind::Tank, 30, 60.0);
    run_steps(&mut app, 20, 100);
    let path = scratch("snapshot.ron");
    let _ = std::fs::remove_file(&path);
    save(&mut app, &path, true, false);
    let at_save = hash(&mut app);
    let steps_at_save = steps(&app);

    let mut resumed = app_on_file(&path, 60.0, false);
    // Loaded, not yet stepped: the same particles, the same clock.
    resumed.update();
    let first = steps(&resumed);
    assert!(first <= steps_at_save + 1);
    // Both run on to the same step; the states agree bit for bit.
    let target = steps_at_save + 15;
    run_steps(&mut app, target, 100);
    let mut again = app_on_file(&path, 60.0, false);
    assert_eq!(
        again
            .world()
            .resource::<SceneFileState>()
            .spec
            .as_ref()
            .and_then(|s| s.snapshot.as_ref())
            .map(|s| s.steps),
        Some(steps_at_save)
    );
    // The first update builds the snapshot and runs one step from it.
    run_steps(&mut again, target, 100);
    assert_eq!(steps(&again), steps(&app));
    assert_eq!(hash(&mut again), hash(&mut app));
    assert_ne!(hash(&mut app), at_save);
}
