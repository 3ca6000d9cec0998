//! The panel's "build" section: the tool selector, dropping bodies, and saving the scene.

use crate::fluid::{
    BodyRequest, FluidGrid, FluidInput, LoadedScene, SaveOutcome, SaveRequest, SceneFileState,
};
use crate::input::{SaveShortcut, Tool, ToolSettings};
use crate::scene_file::save::{SaveError, first_free_name};
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_egui::egui;
use std::path::{Path, PathBuf};

/// What the save row holds between frames.
#[derive(Default)]
pub(super) struct SaveForm {
    /// The file name typed (first free `flipbox-scene-N.ron` to start with).
    name: Option<String>,
    /// Save every particle too.
    snapshot: bool,
    /// A file that exists, waiting for the user to confirm the overwrite.
    confirm: Option<PathBuf>,
}

/// The resources the build section edits, and the scene readouts beside it.
#[derive(SystemParam)]
pub struct BuildPanel<'w, 's> {
    /// What is running (its resolution for the slider).
    pub(super) loaded: Option<Res<'w, LoadedScene>>,
    /// The scene file's state (its last error for the panel).
    pub(super) file_state: Res<'w, SceneFileState>,
    tools: ResMut<'w, ToolSettings>,
    save: MessageWriter<'w, SaveRequest>,
    shortcut: MessageReader<'w, 's, SaveShortcut>,
    outcome: Res<'w, SaveOutcome>,
    form: Local<'s, SaveForm>,
}

/// Draws the section into `ui`.
pub(super) fn section(
    ui: &mut egui::Ui,
    build: &mut BuildPanel,
    input: &mut FluidInput,
    grid: Option<&FluidGrid>,
) {
    ui.label("left button");
    for row in Tool::ALL.chunks(3) {
        ui.horizontal(|ui| {
            for &(tool, _, label) in row {
                ui.radio_value(&mut build.tools.tool, tool, label);
            }
        });
    }
    if matches!(build.tools.tool, Tool::PaintWall | Tool::EraseWall) {
        ui.add(egui::Slider::new(&mut build.tools.brush_radius, 0.0..=0.3).text("brush m"));
    }
    ui.horizontal(|ui| {
        ui.add(
            egui::DragValue::new(&mut build.tools.body_radius)
                .range(0.02..=1.0)
                .speed(0.005)
                .suffix(" m"),
        );
        ui.add(
            egui::DragValue::new(&mut build.tools.body_density)
                .range(1.0..=20_000.0)
                .speed(10.0)
                .suffix(" kg/m³"),
        );
        if ui
            .button("drop body")
            .on_hover_text("a free disk, moved by the water: lighter than 1000 kg/m³ floats")
            .clicked()
            && let Some(grid) = grid
        {
            let g = &grid.0.grid;
            let (lo, hi) = (g.interior_min(), g.interior_max());
            input.add_bodies.push(BodyRequest {
                at: Vec2::new((lo.x + hi.x) * 0.5, lo.y + 0.85 * (hi.y - lo.y)),
                radius: build.tools.body_radius,
                density: build.tools.body_density,
            });
        }
    });

    let form = &mut *build.form;
    let name = form.name.get_or_insert_with(|| {
        first_free_name(Path::new("."), "flipbox-scene")
            .display()
            .to_string()
    });
    ui.horizontal(|ui| {
        ui.add(egui::TextEdit::singleline(name).desired_width(170.0));
        ui.checkbox(&mut form.snapshot, "particles")
            .on_hover_text("also save every particle, to resume exactly where you are");
    });
    let pressed = build.shortcut.read().count() > 0;
    let path = PathBuf::from(name.trim());
    match form.confirm.clone() {
        Some(existing) => {
            ui.horizontal(|ui| {
                ui.colored_label(
                    egui::Color32::from_rgb(255, 200, 90),
                    format!("{} exists: overwrite?", existing.display()),
                );
                if ui.button("overwrite").clicked() {
                    build.save.write(SaveRequest {
                        path: existing.clone(),
                        snapshot: form.snapshot,
                        overwrite: true,
                    });
                    form.confirm = None;
                }
                if ui.button("cancel").clicked() {
                    form.confirm = None;
                }
            });
        }
        None => {
            let clicked = ui
                .button("save scene (Ctrl+S)")
                .on_hover_text(
                    "the tank, walls, obstacles and bodies as they are now, as a scene file",
                )
                .clicked();
            if (clicked || pressed) && !path.as_os_str().is_empty() {
                if path.exists() {
                    form.confirm = Some(path.clone());
                } else {
                    build.save.write(SaveRequest {
                        path: path.clone(),
                        snapshot: form.snapshot,
                        overwrite: false,
                    });
                }
            }
        }
    }
    if let Some(last) = &build.outcome.last {
        match last {
            Ok(saved) => {
                ui.small(format!("saved {}", saved.display()));
                if saved == &path {
                    // Ready for the next save under a new name.
                    *name = first_free_name(Path::new("."), "flipbox-scene")
                        .display()
                        .to_string();
                }
            }
            Err(SaveError::Exists(p)) => {
                ui.small(format!("{} exists", p.display()));
            }
            Err(e) => {
                ui.colored_label(egui::Color32::from_rgb(255, 110, 90), e.to_string());
            }
        }
    }
}
