//! Drawing: particles as soft-edged round quads, obstacles as filled circles, the tank outline, an
//! optional cell-type/pressure overlay and the gravity arrow.
//!
//! Particles are drawn by `particles`, in one draw call. The camera keeps the tank's aspect
//! ratio beside the egui panel on any window size.

pub mod holes;
mod liquid;
mod particles;
mod walls;

pub use liquid::{LiquidMaterial, SplatCamera, SplatMaterial};
pub use particles::{ParticleMaterial, water_color};

use crate::fluid::{ActiveParams, FluidGrid, FluidSettings, ObstacleBody, SloshSettings};
use crate::sim::{CellType, MacGrid};
use bevy::asset::{RenderAssetUsages, uuid_handle};
use bevy::camera::{ScalingMode, Viewport};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use bevy::window::PrimaryWindow;

/// The soft disc every particle quad uses.
pub const PARTICLE_IMAGE: Handle<Image> = uuid_handle!("4f0c3c51-2a5b-4b5e-9a47-6a0d7f1e2b11");
/// Texture size of the disc, px.
const DISC_SIZE: u32 = 32;

pub(crate) fn plugin(app: &mut App) {
    particles::plugin(app);
    liquid::plugin(app);
    walls::plugin(app);
    app.init_resource::<RenderSettings>()
        .init_resource::<PanelWidth>()
        .add_systems(Startup, (make_disc_image, spawn_camera, spawn_overlay))
        .add_systems(
            PostUpdate,
            (
                fit_camera,
                particles::update_particle_buffer,
                sync_obstacles,
                update_overlay,
                draw_tank,
            )
                .before(TransformSystems::Propagate),
        );
}

/// How particles are coloured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Reflect)]
pub enum ColorMode {
    /// By speed (blue → white).
    #[default]
    Speed,
    /// By the density of their cell against rest density.
    Density,
    /// By the pressure of their cell.
    Pressure,
}

/// How the water is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Reflect)]
pub enum Look {
    /// Every particle as a soft round quad.
    #[default]
    Particles,
    /// One surface: the particles splatted, smoothed and cut (`liquid.rs`), with foam and spray.
    Liquid,
}

/// Grid overlay.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Reflect)]
pub enum Overlay {
    /// Nothing.
    #[default]
    Off,
    /// Fluid / air / solid cells.
    CellTypes,
    /// Pressure.
    Pressure,
}

/// Drawing options (the panel edits them).
#[derive(Resource, Reflect, Clone, Debug, PartialEq)]
#[reflect(Resource)]
pub struct RenderSettings {
    /// How the water is drawn. Default: particles.
    pub look: Look,
    /// Particle colouring. Default: speed.
    pub color_mode: ColorMode,
    /// Grid overlay. Default: off.
    pub overlay: Overlay,
    /// Drawn particle diameter against the physical one; above 1 closes the gaps so water reads
    /// as a body. Default: `2.2`.
    pub sprite_scale: f32,
    /// Speed shown as the brightest colour, m/s. Default: `3.0`.
    pub max_speed: f32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            look: Look::Particles,
            color_mode: ColorMode::Speed,
            overlay: Overlay::Off,
            sprite_scale: 2.2,
            max_speed: 3.0,
        }
    }
}

/// Width of the egui side panel in logical pixels; the tank is drawn beside it.
#[derive(Resource, Default, Clone, Copy)]
pub struct PanelWidth(pub f32);

/// Marks the overlay sprite.
#[derive(Component)]
struct GridOverlay;

/// The disc's opacity at `d` radii from its centre: an opaque core and a smooth falloff over the
/// outer 40%.
fn disc_alpha(d: f32) -> f32 {
    let a = ((1.0 - d) / 0.4).clamp(0.0, 1.0);
    a * a * (3.0 - 2.0 * a)
}

fn make_disc_image(mut images: ResMut<Assets<Image>>) {
    let mut data = Vec::with_capacity((DISC_SIZE * DISC_SIZE * 4) as usize);
    let c = (DISC_SIZE as f32 - 1.0) * 0.5;
    for y in 0..DISC_SIZE {
        for x in 0..DISC_SIZE {
            let a = disc_alpha(Vec2::new(x as f32 - c, y as f32 - c).length() / (c + 0.5));
            data.extend_from_slice(&[255, 255, 255, (a * 255.0) as u8]);
        }
    }
    let image = Image::new(
        Extent3d {
            width: DISC_SIZE,
            height: DISC_SIZE,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::RENDER_WORLD,
    );
    let _ = images.insert(&PARTICLE_IMAGE, image);
}

/// Marks the camera that looks at the tank (egui has its own, full-window camera).
#[derive(Component)]
pub struct TankCamera;

fn spawn_camera(mut commands: Commands) {
    commands.spawn((
        TankCamera,
        Camera2d,
        Projection::Orthographic(OrthographicProjection::default_2d()),
    ));
}

fn spawn_overlay(mut commands: Commands) {
    commands.spawn((
        GridOverlay,
        Sprite::default(),
        Transform::from_xyz(0.0, 0.0, -1.0),
        Visibility::Hidden,
    ));
}

/// Keeps the whole tank in view beside the panel, at its aspect ratio, on any window (or
/// offscreen image) size.
fn fit_camera(
    grid: Option<Res<FluidGrid>>,
    window: Query<&Window, With<PrimaryWindow>>,
    panel: Res<PanelWidth>,
    mut camera: Query<(&mut Camera, &mut Projection, &mut Transform), With<TankCamera>>,
) {
    let Some(grid) = grid else { return };
    let Ok((mut camera, mut projection, mut transform)) = camera.single_mut() else {
        return;
    };
    let g = &grid.0.grid;
    let size = Vec2::new(g.nx as f32, g.ny as f32) * g.cell_size;
    let (target, scale) = match window.single() {
        Ok(w) => (w.physical_size(), w.scale_factor()),
        Err(_) => match camera.physical_target_size() {
            Some(t) => (t, 1.0),
            None => return,
        },
    };
    let panel_px = (panel.0 * scale) as u32;
    if target.x <= panel_px + 16 || target.y < 16 {
        return;
    }
    if panel_px > 0 {
        camera.viewport = Some(Viewport {
            physical_position: UVec2::new(panel_px, 0),
            physical_size: UVec2::new(target.x - panel_px, target.y),
            ..default()
        });
    }
    if let Projection::Orthographic(ortho) = &mut *projection {
        ortho.scaling_mode = ScalingMode::AutoMin {
            min_width: size.x * 1.04,
            min_height: size.y * 1.04,
        };
    }
    transform.translation = (size * 0.5).extend(transform.translation.z);
}

fn sync_obstacles(
    mut commands: Commands,
    added: Query<(Entity, &ObstacleBody), Added<ObstacleBody>>,
    mut obstacles: Query<(&ObstacleBody, &mut Transform)>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<ColorMaterial>>,
) {
    for (e, body) in &added {
        let kind = body.0.kind;
        // Hand-moved obstacles orange, fixed ones stone, free bodies the yellow of pine.
        let colour = match kind {
            crate::sim::BodyKind::Draggable => Color::srgb(0.95, 0.45, 0.15),
            crate::sim::BodyKind::Static => Color::srgb(0.62, 0.58, 0.52),
            crate::sim::BodyKind::Free { .. } => Color::srgb(0.93, 0.78, 0.42),
        };
        commands.entity(e).insert((
            Mesh2d(meshes.add(Circle::new(1.0))),
            MeshMaterial2d(materials.add(colour)),
            Transform::default(),
        ));
    }
    for (o, mut t) in &mut obstacles {
        t.translation = o.0.position.extend(1.0);
        t.scale = Vec3::new(o.0.radius, o.0.radius, 1.0);
    }
}

fn draw_tank(
    grid: Option<Res<FluidGrid>>,
    slosh: Res<SloshSettings>,
    active: Res<ActiveParams>,
    settings: Res<FluidSettings>,
    mut gizmos: Gizmos,
) {
    let Some(grid) = grid else { return };
    let g = &grid.0.grid;
    let (lo, hi) = (g.interior_min(), g.interior_max());
    gizmos.rect_2d(
        Isometry2d::from_translation((lo + hi) * 0.5),
        hi - lo,
        Color::srgb(0.8, 0.8, 0.85),
    );
    if slosh.enabled && settings.gravity > 0.0 {
        let centre = Vec2::new((lo.x + hi.x) * 0.5, hi.y - 0.12 * (hi.y - lo.y));
        let dir = active.0.gravity.normalize_or_zero();
        gizmos.arrow_2d(
            centre,
            centre + dir * 0.1 * (hi.y - lo.y),
            Color::srgb(1.0, 0.85, 0.2),
        );
    }
}

fn update_overlay(
    grid: Option<Res<FluidGrid>>,
    settings: Res<RenderSettings>,
    mut overlay: Query<(&mut Sprite, &mut Transform, &mut Visibility), With<GridOverlay>>,
    mut images: ResMut<Assets<Image>>,
) {
    let (Some(grid), Ok((mut sprite, mut transform, mut visibility))) =
        (grid, overlay.single_mut())
    else {
        return;
    };
    if settings.overlay == Overlay::Off {
        *visibility = Visibility::Hidden;
        return;
    }
    *visibility = Visibility::Visible;
    let g = &grid.0.grid;
    let data = overlay_pixels(g, settings.overlay);
    let extent = Extent3d {
        width: g.nx as u32,
        height: g.ny as u32,
        depth_or_array_layers: 1,
    };
    // Rewrite the overlay image in place; a new one only when the grid size changes.
    let reuse = images
        .get(&sprite.image)
        .is_some_and(|image| image.texture_descriptor.size == extent);
    if reuse && let Some(mut image) = images.get_mut(&sprite.image) {
        image.data = Some(data);
    } else {
        let mut image = Image::new(
            extent,
            TextureDimension::D2,
            data,
            TextureFormat::Rgba8UnormSrgb,
            RenderAssetUsages::RENDER_WORLD,
        );
        image.sampler = bevy::image::ImageSampler::nearest();
        sprite.image = images.add(image);
    }
    let size = Vec2::new(g.nx as f32, g.ny as f32) * g.cell_size;
    sprite.custom_size = Some(size);
    transform.translation = (size * 0.5).extend(-1.0);
}

/// The highest pressure in a fluid cell (at least a tiny positive value, so it can divide): the
/// top of the pressure scales.
fn max_fluid_pressure(g: &MacGrid) -> f32 {
    g.fluid_cells
        .iter()
        .map(|&c| g.pressure[c as usize])
        .fold(1e-9f32, f32::max)
}

/// The overlay as RGBA8 sRGB pixels, one per cell, rows from the top: cell types (fluid blue,
/// solid grey, air clear) or the pressure of fluid cells (blue low, red high).
fn overlay_pixels(g: &MacGrid, overlay: Overlay) -> Vec<u8> {
    let max_p = max_fluid_pressure(g);
    let mut data = vec![0u8; g.nx * g.ny * 4];
    for j in 0..g.ny {
        for i in 0..g.nx {
            let c = g.index(i, j);
            let px = ((g.ny - 1 - j) * g.nx + i) * 4;
            let rgba: [u8; 4] = match (overlay, g.cell_type[c]) {
                (Overlay::Off, _) | (_, CellType::Air) => [0, 0, 0, 0],
                (Overlay::CellTypes, CellType::Fluid) => [40, 90, 200, 90],
                (Overlay::CellTypes, CellType::Solid) => [120, 120, 120, 160],
                (Overlay::Pressure, CellType::Fluid) => {
                    let t = (g.pressure[c] / max_p).clamp(0.0, 1.0);
                    [(255.0 * t) as u8, 40, (255.0 * (1.0 - t)) as u8, 140]
                }
                (Overlay::Pressure, CellType::Solid) => [0, 0, 0, 0],
            };
            data[px..px + 4].copy_from_slice(&rgba);
        }
    }
    data
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlay_shows_walls_fluid_and_pressure_with_the_top_row_first() {
        let mut g = MacGrid::new(4, 3, 0.1);
        let wall = g.index(0, 0);
        g.cell_type[wall] = CellType::Solid;
        let (bottom, top) = (g.index(1, 1), g.index(2, 1));
        g.cell_type[bottom] = CellType::Fluid;
        g.cell_type[top] = CellType::Fluid;
        g.pressure[bottom] = 10.0;
        g.pressure[top] = 5.0;
        g.fluid_cells = vec![bottom as u32, top as u32];
        let px = |data: &[u8], i: usize, j: usize| {
            let k = ((3 - 1 - j) * 4 + i) * 4;
            [data[k], data[k + 1], data[k + 2], data[k + 3]]
        };
        let types = overlay_pixels(&g, Overlay::CellTypes);
        assert_eq!(types.len(), 4 * 3 * 4);
        assert_eq!(px(&types, 0, 0), [120, 120, 120, 160], "wall");
        assert_eq!(px(&types, 1, 1), [40, 90, 200, 90], "fluid");
        let pressure = overlay_pixels(&g, Overlay::Pressure);
        assert_eq!(
            px(&pressure, 1, 1),
            [255, 40, 0, 140],
            "highest pressure is red"
        );
        assert_eq!(px(&pressure, 2, 1)[0], 127, "half pressure is half red");
        assert_eq!(px(&pressure, 0, 0)[3], 0, "walls clear");
        assert!(overlay_pixels(&g, Overlay::Off).iter().all(|&b| b == 0));
    }
}
