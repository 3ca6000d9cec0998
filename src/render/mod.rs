//! Drawing: particles as soft-edged round quads, obstacles as filled circles, the tank outline, an
//! optional cell-type/pressure overlay and the gravity arrow.
//!
//! All particles are one dynamic mesh: a textured quad (the soft disc) per particle, rewritten in
//! place each frame from the particles' positions and velocities, drawn in one draw call. Bevy's
//! batched sprites were tried first: every sprite entity costs transform propagation, visibility,
//! extraction and batching each frame, which held 25,752 particles at 135 FPS but 106,908 at only
//! 25 FPS on an H100 (the CPU side, not the GPU, was the limit). The mesh keeps particles free of
//! render components, so the headless simulation's table stays small too.

use crate::fluid::{
    ActiveParams, FluidGrid, FluidSettings, ObstacleBody, Particle, Position, SloshSettings,
    Velocity,
};
use crate::sim::CellType;
use bevy::asset::{RenderAssetUsages, uuid_handle};
use bevy::camera::visibility::NoFrustumCulling;
use bevy::camera::{ScalingMode, Viewport};
use bevy::mesh::{Indices, PrimitiveTopology, VertexAttributeValues};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use bevy::sprite_render::AlphaMode2d;
use bevy::tasks::{ComputeTaskPool, TaskPool};
use bevy::window::PrimaryWindow;

/// The soft disc every particle quad uses.
pub const PARTICLE_IMAGE: Handle<Image> = uuid_handle!("4f0c3c51-2a5b-4b5e-9a47-6a0d7f1e2b11");
/// Texture size of the disc, px.
const DISC_SIZE: u32 = 32;

pub(crate) fn plugin(app: &mut App) {
    app.init_resource::<RenderSettings>()
        .init_resource::<PanelWidth>()
        .add_systems(
            Startup,
            (
                make_disc_image,
                spawn_camera,
                spawn_overlay,
                spawn_particle_mesh,
            ),
        )
        .add_systems(
            PostUpdate,
            (
                fit_camera,
                update_particle_mesh,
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

fn make_disc_image(mut images: ResMut<Assets<Image>>) {
    let mut data = Vec::with_capacity((DISC_SIZE * DISC_SIZE * 4) as usize);
    let c = (DISC_SIZE as f32 - 1.0) * 0.5;
    for y in 0..DISC_SIZE {
        for x in 0..DISC_SIZE {
            let d = Vec2::new(x as f32 - c, y as f32 - c).length() / (c + 0.5);
            // Soft edge: opaque core, smooth falloff over the outer 40%.
            let a = ((1.0 - d) / 0.4).clamp(0.0, 1.0);
            let a = a * a * (3.0 - 2.0 * a);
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

/// Water blue at rest to foam white at speed.
pub fn speed_color(t: f32) -> Color {
    let t = t.clamp(0.0, 1.0);
    let deep = Vec3::new(0.05, 0.30, 0.80);
    let light = Vec3::new(0.35, 0.75, 1.0);
    let foam = Vec3::new(0.95, 0.98, 1.0);
    let c = if t < 0.5 {
        deep.lerp(light, t * 2.0)
    } else {
        light.lerp(foam, (t - 0.5) * 2.0)
    };
    Color::srgb(c.x, c.y, c.z)
}

/// Marks the mesh that draws every particle.
#[derive(Component)]
struct ParticleMesh;

fn spawn_particle_mesh(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<ColorMaterial>>,
) {
    // One invisible quad until the scene loads: an empty mesh upsets Bevy's vertex slab allocator.
    let mut mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::MAIN_WORLD | RenderAssetUsages::RENDER_WORLD,
    );
    mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, vec![[0.0f32; 3]; 4]);
    mesh.insert_attribute(Mesh::ATTRIBUTE_UV_0, CORNERS.map(|c| c.1).to_vec());
    mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, vec![[0.0f32; 4]; 4]);
    mesh.insert_indices(Indices::U32(vec![0, 1, 2, 0, 2, 3]));
    commands.spawn((
        ParticleMesh,
        Mesh2d(meshes.add(mesh)),
        MeshMaterial2d(materials.add(ColorMaterial {
            texture: Some(PARTICLE_IMAGE),
            alpha_mode: AlphaMode2d::Blend,
            ..ColorMaterial::from_color(Color::WHITE)
        })),
        Transform::default(),
        // The mesh changes every frame; its spawn-time bounds would cull it wrongly.
        NoFrustumCulling,
    ));
}

/// Corners of a particle quad, counter-clockwise, with their texture coordinates.
const CORNERS: [([f32; 2], [f32; 2]); 4] = [
    ([-0.5, -0.5], [0.0, 1.0]),
    ([0.5, -0.5], [1.0, 1.0]),
    ([0.5, 0.5], [1.0, 0.0]),
    ([-0.5, 0.5], [0.0, 0.0]),
];

/// Particles per parallel job when refilling the mesh.
const QUADS_PER_JOB: usize = 4096;

/// Writes one quad per particle of `data` into `positions` and `colors` (4 vertices each).
fn write_quads(
    data: &[(Vec2, Vec2)],
    size: f32,
    positions: &mut [[f32; 3]],
    colors: &mut [[f32; 4]],
    color_of: &(impl Fn(Vec2, Vec2) -> [f32; 4] + Sync),
) {
    for ((&(p, v), pq), cq) in data
        .iter()
        .zip(positions.chunks_exact_mut(4))
        .zip(colors.chunks_exact_mut(4))
    {
        for (vertex, (corner, _)) in pq.iter_mut().zip(CORNERS) {
            *vertex = [p.x + corner[0] * size, p.y + corner[1] * size, 0.0];
        }
        cq.fill(color_of(p, v));
    }
}

fn update_particle_mesh(
    particles: Query<(&Position, &Velocity), With<Particle>>,
    mesh: Query<&Mesh2d, With<ParticleMesh>>,
    mut meshes: ResMut<Assets<Mesh>>,
    grid: Option<Res<FluidGrid>>,
    settings: Res<RenderSettings>,
) {
    let (Some(grid), Ok(handle)) = (grid, mesh.single()) else {
        return;
    };
    let Some(mut mesh) = meshes.get_mut(&handle.0) else {
        return;
    };
    let state = &grid.0;
    let g = &state.grid;
    let size = 2.0 * state.particle_radius * settings.sprite_scale;
    let max_p = g
        .fluid_cells
        .iter()
        .map(|&c| g.pressure[c as usize])
        .fold(1e-9f32, f32::max);
    let inv_speed = 1.0 / settings.max_speed.max(1e-3);
    // At least one (invisible) quad: an empty mesh upsets Bevy's vertex slab allocator.
    let data: Vec<(Vec2, Vec2)> = particles.iter().map(|(p, v)| (p.0, v.0)).collect();
    let quads = data.len().max(1);

    // Take the buffers out of the mesh to refill them in place; UVs and indices only change with
    // the particle count.
    let mut positions = match mesh.remove_attribute(Mesh::ATTRIBUTE_POSITION) {
        Some(VertexAttributeValues::Float32x3(v)) => v,
        _ => Vec::new(),
    };
    let mut colors = match mesh.remove_attribute(Mesh::ATTRIBUTE_COLOR) {
        Some(VertexAttributeValues::Float32x4(v)) => v,
        _ => Vec::new(),
    };
    if positions.len() != 4 * quads {
        positions.resize(4 * quads, [0.0; 3]);
        colors.resize(4 * quads, [0.0; 4]);
        mesh.insert_attribute(
            Mesh::ATTRIBUTE_UV_0,
            (0..quads)
                .flat_map(|_| CORNERS.map(|c| c.1))
                .collect::<Vec<_>>(),
        );
        let indices = (0..quads as u32)
            .flat_map(|k| [0, 1, 2, 0, 2, 3].map(|i| 4 * k + i))
            .collect();
        mesh.insert_indices(Indices::U32(indices));
    }
    if data.is_empty() {
        positions.fill([0.0; 3]);
        colors.fill([0.0; 4]);
    }
    let color_of = |p: Vec2, v: Vec2| {
        let value = match settings.color_mode {
            ColorMode::Speed => v.length() * inv_speed,
            ColorMode::Density => {
                let (i, j) = g.cell_of(p);
                (g.density[g.index(i, j)] / g.rest_density - 0.5).clamp(0.0, 1.0)
            }
            ColorMode::Pressure => {
                let (i, j) = g.cell_of(p);
                g.pressure[g.index(i, j)] / max_p
            }
        };
        speed_color(value).to_linear().to_f32_array()
    };
    // One pass over chunks of particles, in parallel on the compute pool.
    let (data, color_of) = (&data, &color_of);
    ComputeTaskPool::get_or_init(TaskPool::default).scope(|s| {
        let chunks = positions
            .chunks_mut(4 * QUADS_PER_JOB)
            .zip(colors.chunks_mut(4 * QUADS_PER_JOB));
        for (k, (pos, col)) in chunks.enumerate() {
            let first = k * QUADS_PER_JOB;
            s.spawn(async move {
                write_quads(&data[first.min(data.len())..], size, pos, col, color_of)
            });
        }
    });
    mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, positions);
    mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, colors);
}

fn sync_obstacles(
    mut commands: Commands,
    added: Query<Entity, Added<ObstacleBody>>,
    mut obstacles: Query<(&ObstacleBody, &mut Transform)>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<ColorMaterial>>,
) {
    for e in &added {
        commands.entity(e).insert((
            Mesh2d(meshes.add(Circle::new(1.0))),
            MeshMaterial2d(materials.add(Color::srgb(0.95, 0.45, 0.15))),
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
    let max_p = g
        .fluid_cells
        .iter()
        .map(|&c| g.pressure[c as usize])
        .fold(1e-9f32, f32::max);
    let mut data = vec![0u8; g.nx * g.ny * 4];
    for j in 0..g.ny {
        for i in 0..g.nx {
            let c = g.index(i, j);
            // Image rows run top to bottom.
            let px = ((g.ny - 1 - j) * g.nx + i) * 4;
            let rgba: [u8; 4] = match settings.overlay {
                Overlay::CellTypes => match g.cell_type[c] {
                    CellType::Fluid => [40, 90, 200, 90],
                    CellType::Air => [0, 0, 0, 0],
                    CellType::Solid => [120, 120, 120, 160],
                },
                _ => {
                    let t = (g.pressure[c] / max_p).clamp(0.0, 1.0);
                    [
                        (255.0 * t) as u8,
                        40,
                        (255.0 * (1.0 - t)) as u8,
                        if g.cell_type[c] == CellType::Fluid {
                            140
                        } else {
                            0
                        },
                    ]
                }
            };
            data[px..px + 4].copy_from_slice(&rgba);
        }
    }
    let image = Image::new(
        Extent3d {
            width: g.nx as u32,
            height: g.ny as u32,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        data,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::RENDER_WORLD,
    );
    let mut image = image;
    image.sampler = bevy::image::ImageSampler::nearest();
    sprite.image = images.add(image);
    let size = Vec2::new(g.nx as f32, g.ny as f32) * g.cell_size;
    sprite.custom_size = Some(size);
    transform.translation = (size * 0.5).extend(-1.0);
}
