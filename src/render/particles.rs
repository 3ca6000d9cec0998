//! Every particle as a soft round quad, in one draw call, by vertex pulling.
//!
//! The mesh is a fixed set of quads whose vertices hold only a corner and their particle's index;
//! a vertex shader ([`particles.wgsl`](./particles.wgsl)) reads each particle's position and colour
//! from a storage buffer. Per frame the CPU writes 16 bytes a particle and uploads nothing else.
//!
//! Drawing 106,908 particles into a 1600×900 image on an H100 takes this design 469 FPS (25,752:
//! 567 FPS; 434,320: 132 FPS). Two designs came first: Bevy's batched sprites (25 FPS: every
//! sprite entity pays for transform propagation, visibility, extraction and batching) and one
//! dynamic mesh rewritten each frame (29 FPS on the same machine: Bevy clones, re-prepares and
//! uploads its 144 bytes a particle). Particles carry no render components, so the headless
//! simulation's table stays small.

use super::{ColorMode, PARTICLE_IMAGE, RenderSettings, max_fluid_pressure};
use crate::fluid::{FluidGrid, Particle, Position, Velocity};
use crate::sim::MacGrid;
use bevy::asset::{AssetPath, RenderAssetUsages, embedded_asset, embedded_path};
use bevy::camera::visibility::NoFrustumCulling;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::render::render_resource::AsBindGroup;
use bevy::render::storage::ShaderBuffer;
use bevy::shader::ShaderRef;
use bevy::sprite_render::{AlphaMode2d, Material2d, Material2dPlugin};
use bevy::tasks::{ComputeTaskPool, TaskPool};

pub(super) fn plugin(app: &mut App) {
    embedded_asset!(app, "particles.wgsl");
    app.add_plugins(Material2dPlugin::<ParticleMaterial>::default())
        .add_systems(Startup, spawn_particle_quads);
}

/// The material of the particle quads: their size, the particle buffer and the disc texture.
#[derive(Asset, TypePath, AsBindGroup, Clone, Debug)]
pub struct ParticleMaterial {
    /// `x`: drawn particle diameter in metres; the rest is padding.
    #[uniform(0)]
    pub quad: Vec4,
    /// One `GpuParticle` per quad of the mesh; unused slots are all zero.
    #[storage(1, read_only)]
    pub particles: Handle<ShaderBuffer>,
    /// The soft disc.
    #[texture(2)]
    #[sampler(3)]
    pub disc: Handle<Image>,
}

impl Material2d for ParticleMaterial {
    fn vertex_shader() -> ShaderRef {
        shader_path()
    }

    fn fragment_shader() -> ShaderRef {
        shader_path()
    }

    fn alpha_mode(&self) -> AlphaMode2d {
        AlphaMode2d::Blend
    }
}

pub(super) fn shader_path() -> ShaderRef {
    ShaderRef::Path(
        AssetPath::from_path_buf(embedded_path!("particles.wgsl")).with_source("embedded"),
    )
}

/// Bytes per particle in the storage buffer: position (2 × f32), sRGBA8 colour, padding. Matches
/// `GpuParticle` in the shader.
const GPU_PARTICLE_BYTES: usize = 16;

/// The entity that draws every particle, and how many quads its mesh holds.
#[derive(Component)]
pub(super) struct ParticleQuads {
    capacity: usize,
}

/// Quads for `n` particles: a power of two, at least 1,024, so the mesh is rebuilt only when the
/// count doubles (or falls to a quarter).
fn capacity_for(n: usize) -> usize {
    n.next_power_of_two().max(1024)
}

/// Corners of a particle quad, counter-clockwise, with their texture coordinates.
const CORNERS: [([f32; 2], [f32; 2]); 4] = [
    ([-0.5, -0.5], [0.0, 1.0]),
    ([0.5, -0.5], [1.0, 1.0]),
    ([0.5, 0.5], [1.0, 0.0]),
    ([-0.5, 0.5], [0.0, 0.0]),
];

/// `capacity` quads, each vertex `(corner x, corner y, particle index)`.
fn quad_mesh(capacity: usize) -> Mesh {
    let mut positions = Vec::with_capacity(4 * capacity);
    let mut uvs = Vec::with_capacity(4 * capacity);
    let mut indices = Vec::with_capacity(6 * capacity);
    for k in 0..capacity {
        for (corner, uv) in CORNERS {
            // Exact: f32 holds every integer below 2^24, far above any particle cap.
            positions.push([corner[0], corner[1], k as f32]);
            uvs.push(uv);
        }
        let first = 4 * k as u32;
        indices.extend([0, 1, 2, 0, 2, 3].map(|i| first + i));
    }
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::RENDER_WORLD,
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
    .with_inserted_attribute(Mesh::ATTRIBUTE_UV_0, uvs)
    .with_inserted_indices(Indices::U32(indices))
}

/// A storage buffer that the render world takes (no copy stays in the main world).
fn particle_buffer(bytes: Vec<u8>) -> ShaderBuffer {
    ShaderBuffer {
        data: Some(bytes),
        asset_usage: RenderAssetUsages::RENDER_WORLD,
        ..default()
    }
}

fn spawn_particle_quads(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut buffers: ResMut<Assets<ShaderBuffer>>,
    mut materials: ResMut<Assets<ParticleMaterial>>,
) {
    let capacity = capacity_for(0);
    commands.spawn((
        ParticleQuads { capacity },
        Mesh2d(meshes.add(quad_mesh(capacity))),
        MeshMaterial2d(materials.add(ParticleMaterial {
            quad: Vec4::ZERO,
            particles: buffers.add(particle_buffer(vec![0; capacity * GPU_PARTICLE_BYTES])),
            disc: PARTICLE_IMAGE,
        })),
        Transform::default(),
        // The quads' corners say nothing about where the particles are.
        NoFrustumCulling,
        super::liquid::DrawnIn(super::Look::Particles),
    ));
}

/// Water colour, sRGB: deep blue at rest through light blue to foam white at `t = 1`.
pub fn water_color(t: f32) -> Vec3 {
    let t = t.clamp(0.0, 1.0);
    let deep = Vec3::new(0.05, 0.30, 0.80);
    let light = Vec3::new(0.35, 0.75, 1.0);
    let foam = Vec3::new(0.95, 0.98, 1.0);
    if t < 0.5 {
        deep.lerp(light, t * 2.0)
    } else {
        light.lerp(foam, (t - 0.5) * 2.0)
    }
}

/// The panel's colour mode as a value in [0, 1] per particle, for [`water_color`].
pub(super) struct ColorScale<'a> {
    mode: ColorMode,
    grid: &'a MacGrid,
    inv_speed: f32,
    inv_max_pressure: f32,
}

impl<'a> ColorScale<'a> {
    /// Speeds scale by `max_speed` (m/s), pressures by the highest fluid-cell pressure.
    pub(super) fn new(mode: ColorMode, grid: &'a MacGrid, max_speed: f32) -> Self {
        Self {
            mode,
            grid,
            inv_speed: 1.0 / max_speed.max(1e-3),
            inv_max_pressure: 1.0 / max_fluid_pressure(grid),
        }
    }

    /// The value of a particle at `p` moving at `v`.
    pub(super) fn value(&self, p: Vec2, v: Vec2) -> f32 {
        let g = self.grid;
        let cell = || {
            let (i, j) = g.cell_of(p);
            g.index(i, j)
        };
        let value = match self.mode {
            ColorMode::Speed => v.length() * self.inv_speed,
            // Rest density reads as the middle of the scale.
            ColorMode::Density => g.density[cell()] / g.rest_density.max(1e-9) - 0.5,
            ColorMode::Pressure => g.pressure[cell()] * self.inv_max_pressure,
        };
        value.clamp(0.0, 1.0)
    }
}

/// Packs an sRGB colour, opaque, as the shader's `unpack4x8unorm` reads it.
fn pack_rgba8(c: Vec3) -> u32 {
    let [r, g, b] = (c.clamp(Vec3::ZERO, Vec3::ONE) * 255.0 + 0.5)
        .to_array()
        .map(|x| x as u32);
    r | (g << 8) | (b << 16) | (255 << 24)
}

/// Particles per parallel job when filling the buffer.
const PARTICLES_PER_JOB: usize = 8192;

/// Writes this frame's particle buffer and, when the count outgrows (or falls far below) the
/// mesh, swaps in a mesh and buffer of the right capacity.
pub(super) fn update_particle_buffer(
    particles: Query<(&Position, &Velocity), With<Particle>>,
    mut quads: Query<(
        &mut ParticleQuads,
        &mut Mesh2d,
        &MeshMaterial2d<ParticleMaterial>,
    )>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut buffers: ResMut<Assets<ShaderBuffer>>,
    mut materials: ResMut<Assets<ParticleMaterial>>,
    grid: Option<Res<FluidGrid>>,
    settings: Res<RenderSettings>,
) {
    let (Some(grid), Ok((mut quads, mut mesh, material))) = (grid, quads.single_mut()) else {
        return;
    };
    let Some(current) = materials.get(&material.0) else {
        return;
    };
    let state = &grid.0;
    let g = &state.grid;
    let data: Vec<(Vec2, Vec2)> = particles.iter().map(|(p, v)| (p.0, v.0)).collect();

    let capacity = capacity_for(data.len());
    let resize = capacity > quads.capacity || capacity * 4 <= quads.capacity;
    let capacity = if resize { capacity } else { quads.capacity };

    let scale = ColorScale::new(settings.color_mode, g, settings.max_speed);
    let color_of = |p: Vec2, v: Vec2| pack_rgba8(water_color(scale.value(p, v)));
    // Slots past the last particle stay zero: alpha 0, not drawn.
    let mut bytes = vec![0u8; capacity * GPU_PARTICLE_BYTES];
    let (data, color_of) = (&data, &color_of);
    ComputeTaskPool::get_or_init(TaskPool::default).scope(|s| {
        for (k, out) in bytes
            .chunks_mut(PARTICLES_PER_JOB * GPU_PARTICLE_BYTES)
            .enumerate()
        {
            let first = (k * PARTICLES_PER_JOB).min(data.len());
            s.spawn(async move {
                for (&(p, v), slot) in data[first..]
                    .iter()
                    .zip(out.chunks_exact_mut(GPU_PARTICLE_BYTES))
                {
                    slot[0..4].copy_from_slice(&p.x.to_le_bytes());
                    slot[4..8].copy_from_slice(&p.y.to_le_bytes());
                    slot[8..12].copy_from_slice(&color_of(p, v).to_le_bytes());
                }
            });
        }
    });

    let size = 2.0 * state.particle_radius * settings.sprite_scale;
    if resize {
        quads.capacity = capacity;
        mesh.0 = meshes.add(quad_mesh(capacity));
        let buffer = buffers.add(particle_buffer(bytes));
        if let Some(mut m) = materials.get_mut(&material.0) {
            m.particles = buffer;
            m.quad.x = size;
        }
        return;
    }
    let buffer = current.particles.clone();
    if current.quad.x != size
        && let Some(mut m) = materials.get_mut(&material.0)
    {
        m.quad.x = size;
    }
    if let Some(mut b) = buffers.get_mut(&buffer) {
        b.data = Some(bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capacity_grows_in_powers_of_two_from_1024() {
        assert_eq!(capacity_for(0), 1024);
        assert_eq!(capacity_for(1024), 1024);
        assert_eq!(capacity_for(1025), 2048);
        assert_eq!(capacity_for(106_908), 131_072);
    }

    #[test]
    fn quad_mesh_tags_every_vertex_with_its_particle() {
        let mesh = quad_mesh(3);
        let Some(bevy::mesh::VertexAttributeValues::Float32x3(p)) =
            mesh.attribute(Mesh::ATTRIBUTE_POSITION)
        else {
            panic!("positions missing");
        };
        assert_eq!(p.len(), 12);
        for (v, pos) in p.iter().enumerate() {
            assert_eq!(pos[2], (v / 4) as f32);
        }
        assert_eq!(mesh.indices().map(|i| i.len()), Some(18));
    }

    fn tank_grid() -> MacGrid {
        let mut g = MacGrid::new(6, 5, 0.1);
        g.rest_density = 2.0;
        let c = g.index(2, 2);
        g.density[c] = 2.0;
        g.pressure[c] = 50.0;
        let right = g.index(3, 2);
        g.fluid_cells = vec![c as u32, right as u32];
        g.pressure[right] = 25.0;
        g
    }

    #[test]
    fn colour_modes_map_speed_density_and_pressure_onto_the_scale() {
        let g = tank_grid();
        let at = Vec2::new(0.25, 0.25);
        let speed = ColorScale::new(ColorMode::Speed, &g, 3.0);
        assert_eq!(speed.value(at, Vec2::ZERO), 0.0);
        assert!((speed.value(at, Vec2::new(0.0, -1.5)) - 0.5).abs() < 1e-6);
        assert_eq!(speed.value(at, Vec2::splat(100.0)), 1.0);
        let density = ColorScale::new(ColorMode::Density, &g, 3.0);
        assert!((density.value(at, Vec2::ZERO) - 0.5).abs() < 1e-6);
        let pressure = ColorScale::new(ColorMode::Pressure, &g, 3.0);
        assert!((pressure.value(at, Vec2::ZERO) - 1.0).abs() < 1e-6);
        assert!((pressure.value(Vec2::new(0.35, 0.25), Vec2::ZERO) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn colour_modes_survive_particles_off_the_grid_and_bad_settings() {
        let g = tank_grid();
        for mode in [ColorMode::Speed, ColorMode::Density, ColorMode::Pressure] {
            let scale = ColorScale::new(mode, &g, -1.0);
            for p in [Vec2::splat(-5.0), Vec2::splat(1e6), Vec2::new(0.59, 0.49)] {
                let v = scale.value(p, Vec2::new(1e30, 0.0));
                assert!((0.0..=1.0).contains(&v), "{mode:?} at {p}: {v}");
            }
        }
    }

    #[test]
    fn packed_colour_is_opaque_srgb_red_first() {
        let c = pack_rgba8(Vec3::new(1.0, 0.0, 0.5));
        assert_eq!(c.to_le_bytes(), [255, 0, 128, 255]);
        // An unused (zero) slot must read as transparent.
        assert_ne!(pack_rgba8(Vec3::ZERO) >> 24, 0);
    }
}
