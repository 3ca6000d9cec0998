//! The window: [`FluidPlugin`] plus drawing, input and the egui panel.

use crate::fluid::SceneSource;
use crate::fluid::{FluidPlugin, SceneSettings};
use crate::render::RenderSettings;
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
        app.add_plugins(crate::input::SandboxInputPlugin);
        crate::ui::plugin(app);
        app.add_plugins((crate::pacing::PacingPlugin, crate::record::RecordPlugin));
    }
}

/// Screenshot mode: how many frames remain before the capture.
#[derive(Resource)]
struct ScreenshotPlan {
    path: PathBuf,
    frames_left: u32,
}

/// What the window does besides running the sandbox.
#[derive(Clone, Debug, Default)]
pub enum Capture {
    /// Nothing: the sandbox runs until closed.
    #[default]
    None,
    /// Render this many frames, save a PNG screenshot and exit.
    Screenshot(PathBuf, u32),
    /// Record a clip of this many simulated seconds as a GIF and exit.
    Clip(PathBuf, f32),
}

/// Opens the sandbox on `scene`, drawn as `look` says, and takes the `capture` asked for. A
/// scene file is watched: saved edits reload it.
pub fn run(scene: SceneSource, look: RenderSettings, capture: Capture) -> AppExit {
    let mut app = App::new();
    if let SceneSource::File(path) = &scene
        && let Err(e) = crate::scene_file::register_scene_dir(&mut app, path)
    {
        eprintln!("error: --scene-file {e}");
        return AppExit::from_code(2);
    }
    app.add_plugins(
        DefaultPlugins
            .set(crate::fluid::task_pool_plugin())
            .set(AssetPlugin {
                watch_for_changes_override: Some(matches!(scene, SceneSource::File(_))),
                ..default()
            })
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
    .insert_resource(look)
    .insert_resource(SceneSettings {
        scene,
        resolution: None,
    });
    match capture {
        Capture::None => {}
        Capture::Screenshot(path, frames) => {
            app.insert_resource(ScreenshotPlan {
                path,
                frames_left: frames,
            })
            .add_systems(Update, take_screenshot);
        }
        Capture::Clip(path, seconds) => {
            app.add_systems(
                Startup,
                move |mut start: MessageWriter<crate::record::StartRecording>| {
                    start.write(crate::record::StartRecording {
                        path: path.clone(),
                        seconds,
                        exit_when_done: true,
                    });
                },
            );
        }
    }
    app.run()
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

/// What [`render_bench`] measured.
#[derive(Clone, Debug, Default)]
pub struct RenderReport {
    /// Particles drawn.
    pub particles: usize,
    /// Frames timed (after the warm-up).
    pub frames: u32,
    /// Their wall time, s.
    pub seconds: f64,
    /// Fixed simulation steps run while timing.
    pub steps: u64,
    /// Simulated time dropped for good while timing, s: beyond pacing's debt, or by Bevy's own
    /// 250 ms cap while pacing does not limit.
    pub lost_seconds: f64,
    /// Simulated time pacing still owed when timing ended, s: dropped by a capped frame, to be
    /// run on later frames with room.
    pub debt_seconds: f64,
    /// Whether physics ran.
    pub physics: bool,
    /// Whether frame pacing capped the catch-up steps.
    pub pacing: bool,
    /// The GPU adapter, as wgpu names it.
    pub adapter: String,
    /// How the water was drawn.
    pub look: crate::render::Look,
}

/// What [`render_bench`] draws, and how.
#[derive(Clone, Copy, Debug)]
pub struct RenderBenchPlan {
    /// Scene to draw.
    pub scene: SceneKind,
    /// Its resolution.
    pub resolution: u32,
    /// Frames to time after the warm-up.
    pub frames: u32,
    /// Whether physics runs.
    pub physics: bool,
    /// Whether frame pacing caps the catch-up steps.
    pub pacing: bool,
    /// How the water is drawn.
    pub look: crate::render::Look,
}

impl RenderReport {
    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-9)
    }
}

#[derive(Resource)]
struct BenchPlan {
    warmup: u32,
    frames: u32,
    seen: u32,
    start: Option<(std::time::Instant, u64, std::time::Duration)>,
}

/// Renders `scene` into a 1600×900 offscreen image for `frames` frames (after a warm-up), with
/// or without physics and frame pacing, and reports the frame rate: the sandbox's drawing
/// without a window, for GPUs on machines with no display.
pub fn render_bench(plan: RenderBenchPlan) -> RenderReport {
    let RenderBenchPlan {
        scene,
        resolution,
        frames,
        physics,
        pacing,
        look,
    } = plan;
    use bevy::app::ScheduleRunnerPlugin;
    use bevy::camera::RenderTarget;
    use bevy::render::render_resource::TextureFormat;
    use bevy::window::ExitCondition;
    use bevy::winit::WinitPlugin;

    let sink = std::sync::Arc::new(std::sync::Mutex::new(RenderReport {
        physics,
        pacing,
        look,
        ..default()
    }));
    let mut app = App::new();
    app.add_plugins(
        DefaultPlugins
            .set(crate::fluid::task_pool_plugin())
            .set(WindowPlugin {
                primary_window: None,
                exit_condition: ExitCondition::DontExit,
                ..default()
            })
            .disable::<WinitPlugin>(),
    )
    .add_plugins(ScheduleRunnerPlugin::run_loop(std::time::Duration::ZERO))
    .add_plugins(FluidPlugin::default())
    .insert_resource(SceneSettings::builtin(scene, Some(resolution)))
    .insert_resource(crate::fluid::StepControl {
        paused: !physics,
        step_requests: 0,
    })
    .insert_resource(BenchPlan {
        warmup: 60,
        frames,
        seen: 0,
        start: None,
    })
    .insert_resource(ReportSink(sink.clone()));
    crate::render::plugin(&mut app);
    app.insert_resource(RenderSettings { look, ..default() });
    app.add_plugins(crate::pacing::PacingPlugin)
        .insert_resource(crate::pacing::PacingSettings {
            enabled: pacing,
            ..default()
        });
    app.add_systems(
        PostStartup,
        |mut commands: Commands,
         mut images: ResMut<Assets<Image>>,
         cams: Query<Entity, With<crate::render::TankCamera>>| {
            let image = Image::new_target_texture(1600, 900, TextureFormat::Rgba8UnormSrgb, None);
            let handle = images.add(image);
            for cam in &cams {
                commands
                    .entity(cam)
                    .insert(RenderTarget::Image(handle.clone().into()));
            }
        },
    )
    .add_systems(Last, time_frames);
    app.run();
    // The runner owns the world once it runs; the report comes back through the shared sink.
    sink.lock().map(|r| r.clone()).unwrap_or_default()
}

/// Where [`time_frames`] leaves its report.
#[derive(Resource)]
struct ReportSink(std::sync::Arc<std::sync::Mutex<RenderReport>>);

fn time_frames(
    mut plan: ResMut<BenchPlan>,
    sink: Res<ReportSink>,
    clock: Res<crate::fluid::SimClock>,
    pacing: Option<Res<crate::pacing::Pacing>>,
    particles: Query<(), With<crate::fluid::Particle>>,
    adapter: Option<Res<bevy::render::renderer::RenderAdapterInfo>>,
    mut exit: MessageWriter<AppExit>,
) {
    plan.seen += 1;
    let (lost, debt) = pacing.map(|p| (p.lost, p.debt)).unwrap_or_default();
    if plan.seen == plan.warmup {
        plan.start = Some((std::time::Instant::now(), clock.steps, lost));
    }
    if let Some((start, steps, lost_before)) = plan.start
        && plan.seen == plan.warmup + plan.frames
    {
        let Ok(mut report) = sink.0.lock() else {
            return;
        };
        report.frames = plan.frames;
        report.seconds = start.elapsed().as_secs_f64();
        report.steps = clock.steps - steps;
        report.lost_seconds = (lost - lost_before).as_secs_f64();
        report.debt_seconds = debt.as_secs_f64();
        report.particles = particles.iter().count();
        report.adapter = adapter
            .map(|a| format!("{} ({:?})", a.name, a.backend))
            .unwrap_or_default();
        exit.write(AppExit::Success);
    }
}
