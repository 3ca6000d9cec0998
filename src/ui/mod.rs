//! The egui control panel: readouts, every setting, and live plots. It edits settings
//! resources only; the fixed systems pick the changes up on their next step.

mod build;

use crate::fluid::{
    FluidDiagnostics, FluidGrid, FluidInput, FluidMessages, FluidSettings, MAX_PARTICLE_CAP,
    SceneSettings, SimClock, SloshSettings, StepControl,
};
use crate::input::{PointerState, SpawnSettings};
use crate::pacing::{Pacing, PacingSettings};
use crate::record::{ClipStatus, StartRecording};
use crate::render::{ColorMode, Look, Overlay, PanelWidth, RenderSettings};
use crate::sim::{SceneKind, scene::resonant_period};
use bevy::camera::CameraOutputMode;
use bevy::camera::visibility::RenderLayers;
use bevy::prelude::*;
use bevy::render::render_resource::BlendState;
use bevy_egui::{
    EguiContexts, EguiGlobalSettings, EguiPrimaryContextPass, PrimaryEguiContext, egui,
};

pub(crate) fn plugin(app: &mut App) {
    app.init_resource::<Rates>()
        .add_systems(Startup, spawn_ui_camera)
        .add_systems(Update, measure_rates)
        .add_systems(EguiPrimaryContextPass, panel);
}

/// egui gets a camera of its own over the whole window, drawn after the tank: the tank camera's
/// viewport leaves room for the panel, and egui must not be shifted by it.
fn spawn_ui_camera(mut commands: Commands, mut egui: ResMut<EguiGlobalSettings>) {
    egui.auto_create_primary_context = false;
    commands.spawn((
        PrimaryEguiContext,
        Camera2d,
        RenderLayers::none(),
        Camera {
            order: 1,
            output_mode: CameraOutputMode::Write {
                blend_state: Some(BlendState::ALPHA_BLENDING),
                clear_color: ClearColorConfig::None,
            },
            clear_color: ClearColorConfig::Custom(Color::NONE),
            ..default()
        },
    ));
}

/// Frame rate and fixed-step rate, smoothed over about a second.
#[derive(Resource, Default, Clone, Copy, Debug)]
pub struct Rates {
    /// Rendered frames per second.
    pub fps: f32,
    /// Fixed simulation steps per real second.
    pub steps_per_second: f32,
    window: f32,
    frames: u32,
    steps_at_start: u64,
}

fn measure_rates(time: Res<Time<Real>>, clock: Res<SimClock>, mut rates: ResMut<Rates>) {
    rates.window += time.delta_secs();
    rates.frames += 1;
    if clock.steps < rates.steps_at_start {
        rates.steps_at_start = clock.steps;
    }
    if rates.window >= 1.0 {
        rates.fps = rates.frames as f32 / rates.window;
        rates.steps_per_second = (clock.steps - rates.steps_at_start) as f32 / rates.window;
        rates.window = 0.0;
        rates.frames = 0;
        rates.steps_at_start = clock.steps;
    }
}

/// A small line plot of `values` painted into the panel.
fn plot(ui: &mut egui::Ui, label: &str, values: &[f32]) {
    let (lo, hi) = values
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    ui.label(format!(
        "{label}: {:.4} (range {:.4}..{:.4})",
        values.last().copied().unwrap_or(0.0),
        lo,
        hi
    ));
    let (rect, _) =
        ui.allocate_exact_size(egui::vec2(ui.available_width(), 48.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
    if values.len() < 2 || !lo.is_finite() {
        return;
    }
    let span = (hi - lo).max(1e-9);
    let points: Vec<egui::Pos2> = values
        .iter()
        .enumerate()
        .map(|(k, &v)| {
            let x = rect.left() + rect.width() * k as f32 / (values.len() - 1) as f32;
            let y = rect.bottom() - rect.height() * (v - lo) / span;
            egui::pos2(x, y)
        })
        .collect();
    painter.add(egui::Shape::line(
        points,
        egui::Stroke::new(1.5, egui::Color32::from_rgb(110, 180, 255)),
    ));
}

#[expect(
    clippy::too_many_arguments,
    reason = "the panel edits every settings resource"
)]
fn panel(
    mut contexts: EguiContexts,
    mut settings: ResMut<FluidSettings>,
    mut scene: ResMut<SceneSettings>,
    mut slosh: ResMut<SloshSettings>,
    mut control: ResMut<StepControl>,
    mut render: ResMut<RenderSettings>,
    mut spawn: ResMut<SpawnSettings>,
    mut input: ResMut<FluidInput>,
    mut panel_width: ResMut<PanelWidth>,
    (diagnostics, messages): (Res<FluidDiagnostics>, Res<FluidMessages>),
    pointer: Res<PointerState>,
    rates: Res<Rates>,
    grid: Option<Res<FluidGrid>>,
    (mut pacing_settings, pacing): (ResMut<PacingSettings>, Res<Pacing>),
    (clip, mut record): (Res<ClipStatus>, MessageWriter<StartRecording>),
    (mut build, mut pending_resolution): (build::BuildPanel, Local<Option<u32>>),
) -> Result {
    let ctx = contexts.ctx_mut()?;
    let d = diagnostics.last;
    let mut root = egui::Ui::new(
        ctx.clone(),
        "flipbox-root".into(),
        egui::UiBuilder::new()
            .layer_id(egui::LayerId::background())
            .max_rect(ctx.viewport_rect()),
    );
    let response = egui::Panel::left("controls").resizable(false).exact_size(330.0).show(&mut root, |ui| {
        // The panel is as tall as the window; whatever does not fit scrolls. (Drawn into a root
        // Ui of our own, the panel does not know the window's height, so it is given here.)
        let height = (ctx.viewport_rect().bottom() - ui.cursor().top() - 6.0).max(100.0);
        egui::ScrollArea::vertical().max_height(height).auto_shrink([false, false]).show(ui, |ui| {
            ui.heading("flipbox");
            ui.label(format!("{:.0} FPS   {:.0} steps/s   {} particles", rates.fps, rates.steps_per_second, d.particles));
            ui.label(format!("{:.2} ms/step, {} sub-step(s)", d.step_ms, d.substeps));
            if pacing.sim_speed < 0.95 && !control.paused {
                ui.colored_label(egui::Color32::from_rgb(255, 200, 90), format!("slow motion: {:.2}× real time, ≤ {} step(s) a frame", pacing.sim_speed, pacing.max_steps))
                    .on_hover_text("the steps cost more than the frame has; pacing runs fewer a frame to keep the window responsive");
            }
            egui::CollapsingHeader::new("stage breakdown").show(ui, |ui| {
                for (name, ms) in d.stages.entries() {
                    ui.label(format!("{name:>13}: {ms:.3} ms"));
                }
            });
            ui.label(format!("solver: {} iterations, residual {:.1e}", d.solver_iterations, d.solver_residual));
            ui.label(format!("volume ratio {:.4}   divergence RMS {:.2e} 1/s", d.volume_ratio, d.div_rms));
            let faults = diagnostics.total_leaks + diagnostics.total_non_finite;
            let fault_colour = if faults > 0 { egui::Color32::from_rgb(255, 110, 90) } else { ui.visuals().text_color() };
            ui.colored_label(fault_colour, format!(
                "leaks {} (since load {})   non-finite {} (since load {})",
                d.leaks, diagnostics.total_leaks, d.non_finite, diagnostics.total_non_finite
            )).on_hover_text("counted before the collision stage repairs them: particles past a wall, held inside or tunnelled through an obstacle; NaN or infinite particles are removed");
            match pointer.world {
                Some(p) => ui.label(format!("cursor ({:.3}, {:.3}) m", p.x, p.y)),
                None => ui.label("cursor: outside"),
            };
            for m in messages.recent.iter().rev().take(3) {
                ui.colored_label(egui::Color32::from_rgb(255, 200, 90), m);
            }

            ui.separator();
            ui.horizontal(|ui| {
                egui::ComboBox::from_label("scene").selected_text(match &scene.scene {
                    crate::fluid::SceneSource::Builtin(kind) => kind.name().to_string(),
                    crate::fluid::SceneSource::File(path) => path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
                }).show_ui(ui, |ui| {
                    for kind in SceneKind::ALL {
                        if ui.selectable_label(scene.kind() == Some(kind), kind.name()).clicked() && scene.kind() != Some(kind) {
                            *scene = SceneSettings::builtin(kind, None);
                        }
                    }
                });
                if ui.button("reset (R)").clicked() {
                    input.reset = true;
                }
            });
            if let Some(e) = &build.file_state.error {
                ui.colored_label(egui::Color32::from_rgb(255, 110, 90), e)
                    .on_hover_text("the last good scene keeps running; fix the file and it reloads");
            }
            let running = build.loaded.as_ref().map_or(100, |l| l.resolution);
            let res = pending_resolution.get_or_insert(running);
            let r = ui.add(egui::Slider::new(res, 16..=400).text("resolution"));
            if (r.drag_stopped() || (r.changed() && !r.dragged())) && *res != running {
                scene.resolution = Some(*res);
            }
            if !r.dragged() && !r.has_focus() {
                *res = running;
            }
            ui.horizontal(|ui| {
                if ui.button(if control.paused { "▶ run (Space)" } else { "⏸ pause (Space)" }).clicked() {
                    control.paused = !control.paused;
                }
                if ui.button("step (.)").clicked() {
                    control.paused = true;
                    control.step_requests += 1;
                }
            });

            ui.separator();
            ui.label("transfer");
            ui.horizontal(|ui| {
                ui.radio_value(&mut settings.apic, false, "PIC/FLIP");
                ui.radio_value(&mut settings.apic, true, "APIC");
                ui.checkbox(&mut settings.midpoint_advection, "midpoint moves").on_hover_text("move particles by the midpoint rule through the grid velocity (second order); off, forward Euler with their own velocity, as Müller's demo. With APIC it opens small holes by the walls, so no built-in scene combines the two");
            });
            ui.add_enabled(!settings.apic, egui::Slider::new(&mut settings.flip_ratio, 0.0..=1.0).text("FLIP ratio"));
            ui.label("pressure solver");
            ui.horizontal(|ui| {
                ui.radio_value(&mut settings.use_sor, false, "PCG");
                ui.radio_value(&mut settings.use_sor, true, "SOR");
            });
            if settings.use_sor {
                ui.add(egui::Slider::new(&mut settings.sor_iterations, 1..=500).logarithmic(true).text("iterations"));
                ui.add(egui::Slider::new(&mut settings.over_relaxation, 1.0..=1.99).text("over-relaxation"));
            } else {
                ui.add(egui::Slider::new(&mut settings.tolerance, 1e-6..=1e-1).logarithmic(true).text("tolerance"));
                ui.checkbox(&mut settings.mic0, "MIC(0) preconditioner (else multigrid)");
            }
            ui.add(egui::Slider::new(&mut settings.separation_iterations, 0..=10).text("separation passes / frame"));
            ui.add(egui::Slider::new(&mut settings.separation_distance, crate::sim::params::MIN_SEPARATION_DISTANCE..=crate::sim::params::MAX_SEPARATION_DISTANCE).text("separation distance")).on_hover_text("in particle diameters: pairs closer than this are pushed apart; below 1, water at rest density can settle without constant pushing, which keeps waves alive");
            ui.checkbox(&mut settings.drift_compensation, "drift compensation");
            ui.checkbox(&mut settings.sub_cell_surface, "sub-cell free surface").on_hover_text("ghost fluid: the surface where the density falls to half, not at the air cell's centre");
            ui.checkbox(&mut settings.cut_solid_faces, "obstacles cut faces").on_hover_text("fractional face weights: the pressure solve sees the obstacle as a circle, not the cells whose centres it holds (free bodies stay voxelised)");
            ui.checkbox(&mut settings.fluid_solve, "fluid solve");
            ui.checkbox(&mut settings.collisions, "collisions");
            ui.add(egui::Slider::new(&mut settings.gravity, 0.0..=30.0).text("gravity m/s²"));

            ui.separator();
            ui.checkbox(&mut slosh.enabled, "gravity sloshing (G)");
            ui.horizontal(|ui| {
                ui.radio_value(&mut slosh.switch, false, "smooth");
                ui.radio_value(&mut slosh.switch, true, "switch");
            });
            ui.add(egui::Slider::new(&mut slosh.period, 0.2..=10.0).text("period s"));
            ui.add(egui::Slider::new(&mut slosh.tilt_degrees, 0.0..=45.0).text("tilt °"));
            if let Some(grid) = &grid
                && ui.button("resonant period").on_hover_text("first sloshing mode: ω² = g·k·tanh(k·h), k = π/L").clicked()
            {
                let size = grid.0.grid.interior_size();
                let depth = (d.surface_left + d.surface_right).max(0.02) * 0.5;
                slosh.period = resonant_period(size.x, depth.min(size.y), settings.gravity.max(0.1));
            }

            ui.separator();
            build::section(ui, &mut build, &mut input, grid.as_deref());

            ui.separator();
            ui.add(egui::Slider::new(&mut spawn.count, 1..=5000).logarithmic(true).text("spawn count"));
            ui.add(egui::Slider::new(&mut settings.max_particles, 1000..=MAX_PARTICLE_CAP).logarithmic(true).text("particle cap"));
            ui.horizontal(|ui| {
                if ui.button("add obstacle").clicked()
                    && let Some(grid) = &grid
                {
                    let g = &grid.0.grid;
                    input.add_obstacles.push((g.interior_min() + g.interior_max()) * 0.5);
                }
                if ui.button("remove obstacle").clicked() {
                    input.remove_obstacle = true;
                }
            });

            ui.horizontal(|ui| {
                ui.checkbox(&mut pacing_settings.enabled, "pacing: keep ≥").on_hover_text("when physics falls behind, run fewer steps a frame (slow motion) rather than freeze the window");
                ui.add_enabled(pacing_settings.enabled, egui::Slider::new(&mut pacing_settings.min_fps, 5.0..=120.0).integer().text("FPS"));
            });

            ui.separator();
            ui.horizontal(|ui| {
                ui.radio_value(&mut render.look, Look::Particles, "particles");
                ui.radio_value(&mut render.look, Look::Liquid, "liquid").on_hover_text("one smooth body of water, with a surface line, foam and spray (L)");
                ui.label("look");
            });
            match &clip.recording {
                Some((path, done, total)) => {
                    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                    let per = crate::record::FRAME_INTERVAL.as_secs_f32();
                    ui.add(egui::ProgressBar::new(*done as f32 / (*total).max(1) as f32).text(format!(
                        "recording {name}: {:.1} / {:.1} s",
                        *done as f32 * per,
                        *total as f32 * per
                    )));
                }
                None => {
                    ui.horizontal(|ui| {
                        let button = ui.button(format!("record {:.0} s clip", crate::record::PANEL_SECONDS))
                            .on_hover_text("the tank view as a GIF, 25 frames per simulated second, into a new flipbox-clip-N.gif in the current folder");
                        if button.clicked() {
                            record.write(StartRecording {
                                path: crate::record::next_free_clip(std::path::Path::new(".")),
                                seconds: crate::record::PANEL_SECONDS,
                                exit_when_done: false,
                            });
                        }
                        if let Some(last) = &clip.last {
                            ui.small(last);
                        }
                    });
                }
            }
            egui::ComboBox::from_label("colour").selected_text(format!("{:?}", render.color_mode)).show_ui(ui, |ui| {
                for m in [ColorMode::Speed, ColorMode::Density, ColorMode::Pressure] {
                    ui.selectable_value(&mut render.color_mode, m, format!("{m:?}"));
                }
            });
            egui::ComboBox::from_label("overlay").selected_text(format!("{:?}", render.overlay)).show_ui(ui, |ui| {
                for o in [Overlay::Off, Overlay::CellTypes, Overlay::Pressure] {
                    ui.selectable_value(&mut render.overlay, o, format!("{o:?}"));
                }
            });
            if render.look == Look::Particles {
                ui.add(egui::Slider::new(&mut render.sprite_scale, 0.5..=4.0).text("particle size ×"));
            }
            if render.color_mode == ColorMode::Speed {
                ui.add(egui::Slider::new(&mut render.max_speed, 0.2..=20.0).logarithmic(true).text("white at m/s"));
            }

            ui.separator();
            let series = |f: fn(&crate::sim::StepDiagnostics) -> f32| diagnostics.history.iter().map(f).collect::<Vec<f32>>();
            plot(ui, "volume ratio", &series(|d| d.volume_ratio));
            plot(ui, "kinetic energy J/m", &series(|d| d.kinetic_energy));
            plot(ui, "divergence RMS 1/s", &series(|d| d.div_rms));
            ui.small("left: the tool · right: water · shift+right: erase · middle: obstacle · 1–5: scenes");
        });
    });
    panel_width.0 = response.response.rect.width();
    Ok(())
}
