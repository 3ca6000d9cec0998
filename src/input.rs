//! Mouse and keys → [`FluidInput`] and the settings, read before the fixed loop each frame.
//!
//! | input | action |
//! |---|---|
//! | left button | the tool's action (below) |
//! | right click / hold | spawn water at the cursor |
//! | shift + right | erase water under the cursor |
//! | middle click | add an obstacle |
//! | Delete / Backspace | remove the newest obstacle |
//! | Space / `.` | pause / single step |
//! | R, G, L, 1–5 | reset, sloshing on/off, look, pick a scene |
//! | Ctrl+S | save the scene (the panel's file name) |
//!
//! The tools ([`Tool`]), picked in the panel or with a key: **D** drag an obstacle or body,
//! **P** pour water, **E** erase water, **W** paint wall, **X** erase wall, **B** draw a box of
//! wall (press at one corner, release at the other).

use crate::fluid::{
    EraseRequest, FluidInput, ObstacleBody, SceneSettings, SloshSettings, SpawnRequest,
    StepControl, WallEdit,
};
use crate::render::TankCamera;
use crate::sim::{BodyKind, SceneKind};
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
            .init_resource::<ToolSettings>()
            .add_message::<SaveShortcut>()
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

/// What the left button does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Reflect)]
pub enum Tool {
    /// Drag the obstacle or body under the cursor (D).
    #[default]
    Drag,
    /// Pour water (P).
    Pour,
    /// Erase water (E).
    EraseWater,
    /// Paint wall cells (W).
    PaintWall,
    /// Erase wall cells (X).
    EraseWall,
    /// A box of wall from press to release (B).
    WallBox,
}

impl Tool {
    /// Every tool with its key and label, in the panel's order.
    pub const ALL: [(Tool, KeyCode, &'static str); 6] = [
        (Tool::Drag, KeyCode::KeyD, "drag (D)"),
        (Tool::Pour, KeyCode::KeyP, "pour (P)"),
        (Tool::EraseWater, KeyCode::KeyE, "erase water (E)"),
        (Tool::PaintWall, KeyCode::KeyW, "paint wall (W)"),
        (Tool::EraseWall, KeyCode::KeyX, "erase wall (X)"),
        (Tool::WallBox, KeyCode::KeyB, "wall box (B)"),
    ];
}

/// The tool and its sizes.
#[derive(Resource, Reflect, Clone, Debug, PartialEq)]
#[reflect(Resource)]
pub struct ToolSettings {
    /// What the left button does. Default: [`Tool::Drag`].
    pub tool: Tool,
    /// Radius of the wall brush, m; clamped to [0, 5]. Default: `0.04`.
    pub brush_radius: f32,
    /// Radius of a body dropped from the panel, m. Default: `0.1`.
    pub body_radius: f32,
    /// Density of a body dropped from the panel, kg/m³. Default: `500`.
    pub body_density: f32,
}

impl Default for ToolSettings {
    fn default() -> Self {
        Self {
            tool: Tool::Drag,
            brush_radius: 0.04,
            body_radius: 0.1,
            body_density: 500.0,
        }
    }
}

/// Ctrl+S was pressed: the panel saves under its file name.
#[derive(Message, Clone, Copy, Debug)]
pub struct SaveShortcut;

/// Where the cursor is, in sim metres, and what a held button is in the middle of.
#[derive(Resource, Default, Clone, Copy, Debug)]
pub struct PointerState {
    /// Cursor in sim metres, if over the tank view.
    pub world: Option<Vec2>,
    /// Time until the next burst while the right button is held, s.
    pub spawn_cooldown: f32,
    /// Where the wall brush was last frame, so a fast stroke leaves no gaps.
    pub last_paint: Option<Vec2>,
    /// The first corner of a wall box being drawn.
    pub box_start: Option<Vec2>,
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

/// Walls painted (or erased) along the stroke from `from` to `to`, a disc every half brush.
pub fn brush_stroke(from: Vec2, to: Vec2, radius: f32, solid: bool) -> Vec<WallEdit> {
    let step = (0.5 * radius).max(1e-3);
    let n = ((to - from).length() / step).ceil().clamp(1.0, 1000.0) as usize;
    (0..=n)
        .map(|k| WallEdit::Disc {
            at: from.lerp(to, k as f32 / n as f32),
            radius,
            solid,
        })
        .collect()
}

#[expect(
    clippy::too_many_arguments,
    reason = "a Bevy system: the buttons, the tool and what each tool edits"
)]
fn pointer_buttons(
    buttons: Res<ButtonInput<MouseButton>>,
    keys: Res<ButtonInput<KeyCode>>,
    time: Res<Time>,
    spawn: Res<SpawnSettings>,
    tools: Res<ToolSettings>,
    obstacles: Query<(Entity, &ObstacleBody)>,
    mut pointer: ResMut<PointerState>,
    mut input: ResMut<FluidInput>,
) {
    let Some(at) = pointer.world else { return };
    let left = buttons.pressed(MouseButton::Left);
    match tools.tool {
        Tool::Drag if buttons.just_pressed(MouseButton::Left) => {
            let hit = obstacles
                .iter()
                .filter(|(_, o)| {
                    o.0.kind != BodyKind::Static && o.0.position.distance(at) < o.0.radius * 1.5
                })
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
        Tool::PaintWall | Tool::EraseWall if left => {
            let from = pointer.last_paint.unwrap_or(at);
            let radius = tools.brush_radius.clamp(0.0, 5.0);
            let solid = tools.tool == Tool::PaintWall;
            input
                .wall_edits
                .extend(brush_stroke(from, at, radius, solid));
            pointer.last_paint = Some(at);
        }
        Tool::WallBox if buttons.just_pressed(MouseButton::Left) => pointer.box_start = Some(at),
        _ => {}
    }
    let pouring = tools.tool == Tool::Pour && left;
    let erasing = tools.tool == Tool::EraseWater && left;
    let right = buttons.pressed(MouseButton::Right);
    if pouring || erasing || right {
        pointer.spawn_cooldown -= time.delta_secs();
        let fresh =
            buttons.just_pressed(MouseButton::Right) || buttons.just_pressed(MouseButton::Left);
        if fresh || pointer.spawn_cooldown <= 0.0 {
            pointer.spawn_cooldown = spawn.interval.max(0.01);
            let shift = keys.any_pressed([KeyCode::ShiftLeft, KeyCode::ShiftRight]);
            if erasing || (right && shift) {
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
    if buttons.just_pressed(MouseButton::Middle) {
        input.add_obstacles.push(at);
    }
}

fn release_buttons(
    buttons: Res<ButtonInput<MouseButton>>,
    mut pointer: ResMut<PointerState>,
    mut input: ResMut<FluidInput>,
) {
    if buttons.pressed(MouseButton::Left) {
        return;
    }
    if input.dragged.is_some() {
        input.dragged = None;
        input.drag_target = None;
    }
    pointer.last_paint = None;
    if let Some(a) = pointer.box_start.take()
        && let Some(b) = pointer.world
    {
        input.wall_edits.push(WallEdit::Box { a, b, solid: true });
    }
}

#[expect(
    clippy::too_many_arguments,
    reason = "a Bevy system: each key edits its own resource"
)]
fn keys(
    keys: Res<ButtonInput<KeyCode>>,
    mut control: ResMut<StepControl>,
    mut scene: ResMut<SceneSettings>,
    mut slosh: ResMut<SloshSettings>,
    mut input: ResMut<FluidInput>,
    mut tools: ResMut<ToolSettings>,
    mut save: MessageWriter<SaveShortcut>,
    render: Option<ResMut<crate::render::RenderSettings>>,
) {
    let ctrl = keys.any_pressed([KeyCode::ControlLeft, KeyCode::ControlRight]);
    if ctrl {
        if keys.just_pressed(KeyCode::KeyS) {
            save.write(SaveShortcut);
        }
        return;
    }
    for (tool, key, _) in Tool::ALL {
        if keys.just_pressed(key) {
            tools.tool = tool;
        }
    }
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
        KeyCode::Digit5,
    ]
    .into_iter()
    .zip(SceneKind::ALL)
    {
        if keys.just_pressed(key) {
            *scene = SceneSettings::builtin(kind, None);
        }
    }
}
