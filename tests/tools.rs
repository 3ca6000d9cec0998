//! The build tools, driven through `FluidInput` as the mouse drives them, and picked with their
//! keys: paint and erase walls, draw a box, pour and erase water. No particle is ever lost to a
//! wall, and painted walls are solid to the grid and to the particles.

mod common;

use bevy::input::ButtonState;
use bevy::prelude::*;
use common::*;
use flipbox::fluid::{FluidGrid, FluidInput, SpawnRequest, WallEdit};
use flipbox::input::{Tool, ToolSettings};
use flipbox::prelude::*;
use flipbox::sim::CellType;

fn edit(app: &mut App, edits: &[WallEdit]) {
    app.world_mut()
        .resource_mut::<FluidInput>()
        .wall_edits
        .extend_from_slice(edits);
    app.update();
}

fn wall_count(app: &App) -> usize {
    app.world().resource::<FluidGrid>().0.walls.count
}

/// Particles whose centre lies in a wall cell.
fn buried(app: &mut App) -> usize {
    let (positions, _) = particles(app);
    let walls = app.world().resource::<FluidGrid>().0.walls.clone();
    positions.iter().filter(|p| walls.contains(**p)).count()
}

#[test]
fn painting_a_wall_through_water_moves_the_water_out_and_loses_none() {
    let mut app = app(SceneKind::Still, 40, 60.0);
    run_steps(&mut app, 2, 50);
    let n = particle_count(&mut app);
    // A disc brush of 0.1 m in the middle of the water, and a box across it.
    edit(
        &mut app,
        &[
            WallEdit::Disc {
                at: Vec2::new(0.5, 0.2),
                radius: 0.1,
                solid: true,
            },
            WallEdit::Box {
                a: Vec2::new(1.2, 0.0),
                b: Vec2::new(1.3, 0.4),
                solid: true,
            },
        ],
    );
    assert!(wall_count(&app) > 40, "{}", wall_count(&app));
    assert_eq!(particle_count(&mut app), n);
    assert_eq!(buried(&mut app), 0);
    // The grid sees them as solid, and the water stays out over a second of flow.
    run_steps(&mut app, 62, 200);
    let grid = &app.world().resource::<FluidGrid>().0;
    let walls = grid.walls.clone();
    let solid_walls = (0..walls.cells.len())
        .filter(|&c| walls.cells[c])
        .all(|c| grid.grid.cell_type[c] == CellType::Solid);
    assert!(solid_walls);
    assert_eq!(buried(&mut app), 0);
    assert_eq!(particle_count(&mut app), n);
    assert_eq!(last(&app).leaks, 0);
    // Erasing gives the cells back.
    edit(
        &mut app,
        &[WallEdit::Box {
            a: Vec2::new(0.0, 0.0),
            b: Vec2::new(3.0, 3.0),
            solid: false,
        }],
    );
    assert_eq!(wall_count(&app), 0);
}

#[test]
fn each_tool_key_picks_its_tool_and_the_left_button_uses_it() {
    let mut app = controls_app(SceneKind::Still, 40);
    run_steps(&mut app, 2, 50);
    let n = particle_count(&mut app);
    let picked = |app: &App| app.world().resource::<ToolSettings>().tool;

    // W: paint a stroke from (0.3, 0.7) to (0.9, 0.7) above the water.
    tap(&mut app, KeyCode::KeyW);
    assert_eq!(picked(&app), Tool::PaintWall);
    point(&mut app, Some(Vec2::new(0.3, 0.7)));
    mouse(&mut app, MouseButton::Left, ButtonState::Pressed);
    app.update();
    point(&mut app, Some(Vec2::new(0.9, 0.7)));
    app.update();
    mouse(&mut app, MouseButton::Left, ButtonState::Released);
    app.update();
    let stroke = wall_count(&app);
    // 0.6 m at 0.025 m cells, a brush of 0.04 m: a band about three cells tall, no gaps.
    assert!(stroke >= 24 * 3, "{stroke} cells");

    // X: erase part of it.
    tap(&mut app, KeyCode::KeyX);
    assert_eq!(picked(&app), Tool::EraseWall);
    point(&mut app, Some(Vec2::new(0.6, 0.7)));
    mouse(&mut app, MouseButton::Left, ButtonState::Pressed);
    app.update();
    mouse(&mut app, MouseButton::Left, ButtonState::Released);
    app.update();
    assert!(wall_count(&app) < stroke);

    // B: a box from press to release.
    let before = wall_count(&app);
    tap(&mut app, KeyCode::KeyB);
    point(&mut app, Some(Vec2::new(1.4, 0.6)));
    mouse(&mut app, MouseButton::Left, ButtonState::Pressed);
    app.update();
    point(&mut app, Some(Vec2::new(1.6, 0.8)));
    app.update();
    mouse(&mut app, MouseButton::Left, ButtonState::Released);
    app.update();
    assert_eq!(wall_count(&app) - before, 8 * 8);

    // P: pour with the left button; E: erase with it.
    tap(&mut app, KeyCode::KeyP);
    point(&mut app, Some(Vec2::new(1.0, 0.9)));
    mouse(&mut app, MouseButton::Left, ButtonState::Pressed);
    app.update();
    mouse(&mut app, MouseButton::Left, ButtonState::Released);
    app.update();
    let poured = particle_count(&mut app);
    assert!(poured > n, "{poured} vs {n}");
    tap(&mut app, KeyCode::KeyE);
    point(&mut app, Some(Vec2::new(1.0, 0.3)));
    mouse(&mut app, MouseButton::Left, ButtonState::Pressed);
    app.update();
    mouse(&mut app, MouseButton::Left, ButtonState::Released);
    app.update();
    assert!(particle_count(&mut app) < poured);

    // D: back to dragging; a left click in the water paints nothing.
    tap(&mut app, KeyCode::KeyD);
    let walls = wall_count(&app);
    point(&mut app, Some(Vec2::new(0.2, 0.2)));
    mouse(&mut app, MouseButton::Left, ButtonState::Pressed);
    app.update();
    mouse(&mut app, MouseButton::Left, ButtonState::Released);
    app.update();
    assert_eq!(wall_count(&app), walls);
    assert!(!last(&app).has_nan());

    // Ctrl+S asks the panel to save (and picks no tool: D stays).
    key(&mut app, KeyCode::ControlLeft, ButtonState::Pressed);
    key(&mut app, KeyCode::KeyS, ButtonState::Pressed);
    app.update();
    let saves = app
        .world_mut()
        .resource_mut::<Messages<flipbox::input::SaveShortcut>>()
        .drain()
        .count();
    assert_eq!(saves, 1, "Ctrl+S sent no save");
    key(&mut app, KeyCode::KeyS, ButtonState::Released);
    key(&mut app, KeyCode::ControlLeft, ButtonState::Released);
    app.update();
    assert_eq!(picked(&app), Tool::Drag);
}

#[test]
fn water_poured_into_a_painted_cup_stays_in_it() {
    let mut app = app(SceneKind::Still, 40, 60.0);
    run_steps(&mut app, 2, 50);
    // Empty the tank, then build a cup well above the tank floor: a floor, and two walls up to
    // the lid (a blob dropped in splashes high up the sides).
    app.world_mut()
        .resource_mut::<FluidInput>()
        .erases
        .push(flipbox::fluid::EraseRequest {
            at: Vec2::new(1.0, 0.5),
            radius: 3.0,
        });
    app.update();
    assert_eq!(particle_count(&mut app), 0);
    edit(
        &mut app,
        &[
            WallEdit::Box {
                a: Vec2::new(0.6, 0.4),
                b: Vec2::new(1.4, 0.45),
                solid: true,
            },
            WallEdit::Box {
                a: Vec2::new(0.6, 0.4),
                b: Vec2::new(0.65, 1.1),
                solid: true,
            },
            WallEdit::Box {
                a: Vec2::new(1.35, 0.4),
                b: Vec2::new(1.4, 1.1),
                solid: true,
            },
        ],
    );
    app.world_mut()
        .resource_mut::<FluidInput>()
        .spawns
        .push(SpawnRequest {
            at: Vec2::new(1.0, 0.72),
            count: 800,
        });
    run_steps(&mut app, 180, 400);
    let (positions, _) = particles(&mut app);
    assert!(positions.len() >= 790, "{}", positions.len());
    let outside = positions
        .iter()
        .filter(|p| !(p.x > 0.65 && p.x < 1.35 && p.y > 0.45))
        .count();
    let stray: Vec<_> = positions
        .iter()
        .filter(|p| !(p.x > 0.65 && p.x < 1.35 && p.y > 0.45))
        .take(10)
        .collect();
    assert_eq!(outside, 0, "{outside} particles left the cup: {stray:?}");
    assert_eq!(last(&app).leaks, 0);
}
