//! Mouse and keys → [`FluidInput`] and the settings, read before the fixed loop each frame.
//!
//! | input | action |
//! |---|---|
//! | left drag | move the obstacle under the cursor |
//! | right click / hold | spawn water at the cursor |
//! | shift + right | erase water under the cursor |
//! | middle click | add an obstacle |
//! | Delete / Backspace | remove the newest obstacle |
//! | Space / `.` | pause / single step |
//! | R, G, 1–4 | reset, sloshing on/off, pick a scene |

use crate::fluid::{
    EraseRequest, FluidInput, ObstacleBody, SceneSettings, SloshSettings, SpawnRequest, StepControl,
};
use crate::render::TankCamera;
use crate::sim::SceneKind;
use bevy::prelude::*;
use bevy::window::PrimaryWindow;
use bevy_egui::input::{egui_wants_any_keyboard_input, egui_wants_any_pointer_input};

/// Mouse and keys → [`FluidInput`], [`StepControl`], [`SceneSettings`] and [`SloshSettings`].
/// Needs Bevy's `InputPlugin` and bevy_egui's `EguiWantsInput` (the panel claims the pointer and
/// keyboard when it wants them); without a window, [`PointerState::world`] is left to whoever
/// sets it, which is how the headless tests point.
pub struct SandboxInputPlugin;

impl Plugin for SandboxInputPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PointerState>()
            .init_resource::<SpawnSettings>()
            .add_systems(
                RunFixedMainLoop,
                (
                    track_cursor,
                    pointer_buttons.run_if(not(egui_wants_any_pointer_input)),
                    release_buttons,
                    keys.run_if(not(egui_wants_any_keyboard_input)),
                )
                    .chain()
                    .in_set(RunFixedMainLoopSystems::BeforeFixedMainLoop),
            );
    }
}

/// How much water the right button adds or removes.
#[derive(Resource, Reflect, Clone, Debug, PartialEq)]
#[reflect(Resource)]
pub struct SpawnSettings {
    /// Particles per burst; clamped to [1, 20000]. Default: `400`.
    pub count: usize,
    /// Seconds between bursts while the button is held. Default: `0.1`.
    pub interval: f32,
    /// Erase radius, m. Default: `0.15`.
    pub erase_radius: f32,
}

impl Default for SpawnSettings {
    fn default() -> Self {
        Self {
            count: 400,
            interval: 0.1,
            erase_radius: 0.15,
        }
    }
}

/// Where the cursor is, in sim metres, and the hold timer.
#[derive(Resource, Default, Clone, Copy, Debug)]
pub struct PointerState {
    /// Cursor in sim metres, if over the tank view.
    pub world: Option<Vec2>,
    /// Time until the next burst while the right button is held, s.
    pub spawn_cooldown: f32,
}

fn track_cursor(
    window: Query<&Window, With<PrimaryWindow>>,
    camera: Query<(&Camera, &GlobalTransform), With<TankCamera>>,
    mut pointer: ResMut<PointerState>,
    mut input: ResMut<FluidInput>,
) {
    if let Ok(window) = window.single() {
        pointer.world = (|| {
            let cursor = window.cursor_position()?;
            let (camera, transform) = camera.single().ok()?;
            // Only over the tank's view: the panel beside it belongs to egui, whose own
            // pointer test does not see a side panel drawn into the background layer.
            if !camera.logical_viewport_rect()?.contains(cursor) {
                return None;
            }
            camera.viewport_to_world_2d(transform, cursor).ok()
        })();
    }
    if input.dragged.is_some() {
        input.drag_target = pointer.world.or(input.drag_target);
    }
}

fn pointer_buttons(
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    time: Res<Time>,
    spawn: Res<SpawnSettings>,
    obstacles: Query<(Entity, &ObstacleBody)>,
    mut pointer: ResMut<PointerState>,
    mut input: ResMut<FluidInput>,
) {
    let Some(at) = pointer.world else { return };
    if buttons.just_pressed(MouseButton::Left) {
        let hit = obstacles
            .iter()
            .filter(|(_, o)| o.0.position.distance(at) < o.0.radius * 1.5)
            .min_by(|a, b| {
                a.1.0
                    .position
                    .distance(at)
                    .total_cmp(&b.1.0.position.distance(at))
            });
        if let Some((entity, _)) = hit {
            input.dragged = Some(entity);
            input.drag_target = Some(at);
        }
    }
    if buttons.just_pressed(MouseButton::Middle) {
        input.add_obstacles.push(at);
    }
    if buttons.pressed(MouseButton::Right) {
        pointer.spawn_cooldown -= time.delta_secs();
        if buttons.just_pressed(MouseButton::Right) || pointer.spawn_cooldown <= 0.0 {
            pointer.spawn_cooldown = spawn.interval.max(0.01);
            if keys.any_pressed([KeyCode::ShiftLeft, KeyCode::ShiftRight]) {
                input.erases.push(EraseRequest {
                    at,
                    radius: spawn.erase_radius.clamp(0.01, 5.0),
                });
            } else {
                input.spawns.push(SpawnRequest {
                    at,
                    count: spawn.count.clamp(1, 20_000),
                });
            }
        }
    }
}

fn release_buttons(buttons: Res<ButtonInput<MouseButton>>, mut input: ResMut<FluidInput>) {
    if !buttons.pressed(MouseButton::Left) && input.dragged.is_some() {
        input.dragged = None;
        input.drag_target = None;
    }
}

fn keys(
    keys: Res<ButtonInput<KeyCode>>,
    mut control: ResMut<StepControl>,
    mut scene: ResMut<SceneSettings>,
    mut slosh: ResMut<SloshSettings>,
    mut input: ResMut<FluidInput>,
    render: Option<ResMut<crate::render::RenderSettings>>,
) {
    if keys.just_pressed(KeyCode::KeyL)
        && let Some(mut render) = render
    {
        use crate::render::Look;
        render.look = match render.look {
            Look::Particles => Look::Liquid,
            Look::Liquid => Look::Particles,
        };
    }
    if keys.just_pressed(KeyCode::Space) {
        control.paused = !control.paused;
    }
    if keys.just_pressed(KeyCode::Period) {
        control.paused = true;
        control.step_requests += 1;
    }
    if keys.just_pressed(KeyCode::KeyR) {
        input.reset = true;
    }
    if keys.just_pressed(KeyCode::KeyG) {
        slosh.enabled = !slosh.enabled;
    }
    if keys.any_just_pressed([KeyCode::Delete, KeyCode::Backspace]) {
        input.remove_obstacle = true;
    }
    for (key, kind) in [
        KeyCode::Digit1,
        KeyCode::Digit2,
        KeyCode::Digit3,
        KeyCode::Digit4,
    ]
    .into_iter()
    .zip(SceneKind::ALL)
    {
        if keys.just_pressed(key) {
            *scene = SceneSettings {
                scene: kind,
                resolution: kind.default_resolution(),
            };
        }
    }
}
