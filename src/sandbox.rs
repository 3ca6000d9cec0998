//! The window: [`FluidPlugin`] plus drawing, input and the egui panel.

use crate::fluid::{FluidPlugin, SceneSettings};
use crate::sim::SceneKind;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
use bevy::window::WindowResolution;
use bevy_egui::EguiPlugin;
use std::path::PathBuf;

/// Rendering, input and UI on top of [`FluidPlugin`] (which it adds).
pub struct SandboxPlugin;

impl Plugin for SandboxPlugin {
    fn build(&self, app: &mut App) {
        app.add_plugins((FluidPlugin::default(), EguiPlugin::default()));
        crate::render::plugin(app);
        crate::input::plugin(app);
        crate::ui::plugin(app);
    }
}

/// Screenshot mode: how many frames remain before the capture.
#[derive(Resource)]
struct ScreenshotPlan {
    path: PathBuf,
    frames_left: u32,
}

/// Opens the sandbox on `scene`; with `screenshot`, renders `frames` frames, saves a PNG and exits.
pub fn run(scene: SceneKind, screenshot: Option<PathBuf>, frames: u32) {
    let mut app = App::new();
    app.add_plugins(
        DefaultPlugins
            .set(crate::fluid::task_pool_plugin())
            .set(WindowPlugin {
                primary_window: Some(Window {
                    title: "flipbox — FLIP water sandbox".into(),
                    resolution: WindowResolution::new(1600, 900),
                    ..default()
                }),
                ..default()
            }),
    )
    .add_plugins(SandboxPlugin)
    .insert_resource(SceneSettings {
        scene,
        resolution: scene.default_resolution(),
    });
    if let Some(path) = screenshot {
        app.insert_resource(ScreenshotPlan {
            path,
            frames_left: frames,
        })
        .add_systems(Update, take_screenshot);
    }
    app.run();
}

fn take_screenshot(mut commands: Commands, plan: Option<ResMut<ScreenshotPlan>>) {
    let Some(mut plan) = plan else { return };
    if plan.frames_left > 0 {
        plan.frames_left -= 1;
        return;
    }
    let path = plan.path.clone();
    commands
        .spawn(Screenshot::primary_window())
        .observe(save_to_disk(path))
        .observe(
            |_: On<ScreenshotCaptured>, mut exit: MessageWriter<AppExit>| {
                exit.write(AppExit::Success);
            },
        );
    commands.remove_resource::<ScreenshotPlan>();
}
