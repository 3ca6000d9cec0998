//! The liquid look: the particles as one body of water with a clean surface line.
//!
//! Screen-space fluid rendering in two passes, after van der Laan, Green & Sainz, *Screen Space
//! Fluid Rendering with Curvature Flow* (I3D 2009), reduced to 2D:
//!
//! 1. **Splat.** A camera of its own draws every particle into an offscreen `Rgba16Float` image at
//!    half the tank's on-screen resolution, as a smooth kernel of four particle diameters, with
//!    additive blending: each texel ends up holding `Σ w` (how much water covers it) and
//!    `Σ w·colour` (so the colour modes survive as a weighted mean). The kernels overlap wherever
//!    water is continuous, so the one-particle holes and gaps of the particle look are filled.
//! 2. **Surface.** One quad over the tank reads the image through a small blur and cuts it at
//!    0.45 of the weight of water at rest: inside is water, shaded by its colour and lit through
//!    the gradient of the field near the rim (a fake normal, which brightens the surface line); a
//!    band just under the cut reads as foam; isolated particles below the cut, whose kernels
//!    stand alone, are drawn as spray. A cut near half the rest weight puts the surface where the
//!    particles end on a flat surface.
//!
//! The particle buffer and quads are the particle look's ([`super::particles`]): the splat pass
//! only draws them again with another material, so switching looks costs nothing per particle.

use super::particles::{ParticleMaterial, ParticleQuads};
use super::{Look, PARTICLE_IMAGE, RenderSettings, TankCamera, disc_alpha};
use crate::fluid::FluidGrid;
use bevy::asset::{AssetPath, embedded_asset, embedded_path};
use bevy::camera::visibility::{NoFrustumCulling, RenderLayers};
use bevy::camera::{Hdr, RenderTarget, ScalingMode};
use bevy::mesh::MeshVertexBufferLayoutRef;
use bevy::prelude::*;
use bevy::render::render_resource::{
    AsBindGroup, BlendComponent, BlendFactor, BlendOperation, BlendState, RenderPipelineDescriptor,
    SpecializedMeshPipelineError, TextureFormat,
};
use bevy::render::storage::ShaderBuffer;
use bevy::shader::{ShaderDefVal, ShaderRef};
use bevy::sprite_render::{AlphaMode2d, Material2d, Material2dKey, Material2dPlugin};

/// The render layer only the splat camera sees.
const SPLAT_LAYER: usize = 1;
/// Kernel diameter against the particle's: wide enough to bridge the one-cell gaps FLIP leaves
/// between particles.
pub const SPLAT_SCALE: f32 = 4.0;
/// The surface cut, as a share of the weight of water at rest.
pub const SURFACE_CUT: f32 = 0.45;
/// Below this share of the rest weight nothing is drawn; between it and the cut, spray.
pub const SPRAY_CUT: f32 = 0.12;
/// The offscreen image has at most this share of the tank's on-screen pixels per axis.
const TARGET_SCALE: f32 = 0.5;

pub(super) fn plugin(app: &mut App) {
    embedded_asset!(app, "liquid.wgsl");
    app.add_plugins((
        Material2dPlugin::<SplatMaterial>::default(),
        Material2dPlugin::<LiquidMaterial>::default(),
    ))
    .add_systems(Startup, spawn_liquid)
    .add_systems(
        PostUpdate,
        (
            (fit_splat_camera, fit_surface).chain(),
            sync_splats,
            show_look,
        )
            .after(super::particles::update_particle_buffer)
            .after(super::fit_camera)
            .before(TransformSystems::Propagate),
    );
}

/// The particles drawn as additive kernels into the offscreen image. Shares the particle look's
/// vertex shader and buffer.
#[derive(Asset, TypePath, AsBindGroup, Clone, Debug)]
pub struct SplatMaterial {
    /// `x`: kernel diameter in metres, `y`: the kernel's peak weight; the rest is padding.
    #[uniform(0)]
    pub quad: Vec4,
    /// The particle look's buffer.
    #[storage(1, read_only)]
    pub particles: Handle<ShaderBuffer>,
    /// The kernel's shape.
    #[texture(2)]
    #[sampler(3)]
    pub disc: Handle<Image>,
}

impl Material2d for SplatMaterial {
    fn vertex_shader() -> ShaderRef {
        super::particles::shader_path()
    }

    fn fragment_shader() -> ShaderRef {
        super::particles::shader_path()
    }

    fn alpha_mode(&self) -> AlphaMode2d {
        AlphaMode2d::Blend
    }

    fn specialize(
        descriptor: &mut RenderPipelineDescriptor,
        _layout: &MeshVertexBufferLayoutRef,
        _key: Material2dKey<Self>,
    ) -> Result<(), SpecializedMeshPipelineError> {
        let add = BlendComponent {
            src_factor: BlendFactor::One,
            dst_factor: BlendFactor::One,
            operation: BlendOperation::Add,
        };
        if let Some(fragment) = descriptor.fragment.as_mut() {
            fragment
                .shader_defs
                .push(ShaderDefVal::Bool("SPLAT".into(), true));
            for target in fragment.targets.iter_mut().flatten() {
                target.blend = Some(BlendState {
                    color: add,
                    alpha: add,
                });
            }
        }
        Ok(())
    }
}

/// The surface pass: reads the splat image and draws water, foam and spray over the tank.
#[derive(Asset, TypePath, AsBindGroup, Clone, Debug)]
pub struct LiquidMaterial {
    /// `xy`: one texel of the splat image in uv units; `z`: the weight of water at rest;
    /// `w`: the kernel's radius in cells.
    #[uniform(0)]
    pub params: Vec4,
    /// `x`: `SURFACE_CUT`, `y`: `SPRAY_CUT`, `zw`: the wall thickness (one cell) in uv units.
    #[uniform(3)]
    pub cuts: Vec4,
    /// The splat image.
    #[texture(1)]
    #[sampler(2)]
    pub splats: Handle<Image>,
}

impl Material2d for LiquidMaterial {
    fn fragment_shader() -> ShaderRef {
        ShaderRef::Path(
            AssetPath::from_path_buf(embedded_path!("liquid.wgsl")).with_source("embedded"),
        )
    }

    fn alpha_mode(&self) -> AlphaMode2d {
        AlphaMode2d::Blend
    }
}

/// The camera that draws the splats.
#[derive(Component)]
pub struct SplatCamera;

/// The entity that draws every particle as a kernel.
#[derive(Component)]
struct SplatQuads;

/// The quad over the tank that draws the surface.
#[derive(Component)]
struct LiquidSurface;

/// The offscreen image and its size in texels.
#[derive(Resource)]
struct SplatTarget {
    image: Handle<Image>,
    size: UVec2,
}

fn splat_image(size: UVec2) -> Image {
    Image::new_target_texture(size.x, size.y, TextureFormat::Rgba16Float, None)
}

fn spawn_liquid(
    mut commands: Commands,
    mut images: ResMut<Assets<Image>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut splats: ResMut<Assets<SplatMaterial>>,
    mut liquids: ResMut<Assets<LiquidMaterial>>,
) {
    let size = UVec2::new(64, 64);
    let image = images.add(splat_image(size));
    commands.spawn((
        SplatCamera,
        Camera2d,
        Camera {
            order: -1,
            is_active: false,
            clear_color: ClearColorConfig::Custom(Color::NONE),
            ..default()
        },
        Hdr,
        Msaa::Off,
        RenderTarget::Image(image.clone().into()),
        RenderLayers::layer(SPLAT_LAYER),
    ));
    commands.spawn((
        SplatQuads,
        Mesh2d(Handle::default()),
        MeshMaterial2d(splats.add(SplatMaterial {
            quad: Vec4::ZERO,
            particles: Handle::default(),
            disc: PARTICLE_IMAGE,
        })),
        Transform::default(),
        NoFrustumCulling,
        RenderLayers::layer(SPLAT_LAYER),
        DrawnIn(Look::Liquid),
    ));
    commands.spawn((
        LiquidSurface,
        Mesh2d(meshes.add(Rectangle::new(1.0, 1.0))),
        MeshMaterial2d(liquids.add(LiquidMaterial {
            params: Vec4::ZERO,
            cuts: Vec4::ZERO,
            splats: image.clone(),
        })),
        Transform::from_xyz(0.0, 0.0, 0.5),
        DrawnIn(Look::Liquid),
    ));
    commands.insert_resource(SplatTarget { image, size });
}

/// Mean of the kernel texture's alpha over its square: the kernel's integral is this times the
/// square of its diameter.
pub fn disc_mean() -> f32 {
    let n = 64;
    let c = (n as f32 - 1.0) * 0.5;
    let mut sum = 0.0;
    for y in 0..n {
        for x in 0..n {
            sum += disc_alpha(Vec2::new(x as f32 - c, y as f32 - c).length() / (c + 0.5));
        }
    }
    sum / (n * n) as f32
}

/// The summed kernel weight of still water at `rest_density` particles per cell of size `h`,
/// for kernels of diameter `d` and peak weight `peak`.
pub fn rest_weight(rest_density: f32, h: f32, d: f32, peak: f32) -> f32 {
    peak * disc_mean() * d * d * rest_density / (h * h)
}

/// Texels of the splat image for a tank of `tank_px` on-screen pixels.
pub fn target_size(tank_px: Vec2) -> UVec2 {
    (tank_px * TARGET_SCALE)
        .ceil()
        .clamp(Vec2::splat(16.0), Vec2::splat(4096.0))
        .as_uvec2()
}

/// The tank camera, read to size the splat image.
type TankView<'w, 's> =
    Query<'w, 's, (&'static Camera, &'static Projection), (With<TankCamera>, Without<SplatCamera>)>;
/// The splat camera's target, projection and placement.
type SplatView<'w, 's> = Query<
    'w,
    's,
    (
        &'static mut RenderTarget,
        &'static mut Projection,
        &'static mut Transform,
    ),
    With<SplatCamera>,
>;

/// Keeps the splat camera on the tank and its image at half the tank's on-screen size.
fn fit_splat_camera(
    grid: Option<Res<FluidGrid>>,
    mut target: ResMut<SplatTarget>,
    mut images: ResMut<Assets<Image>>,
    tank: TankView,
    mut splat: SplatView,
) {
    let Some(grid) = grid else { return };
    let (
        Ok((camera, Projection::Orthographic(_))),
        Ok((mut render_target, mut projection, mut at)),
    ) = (tank.single(), splat.single_mut())
    else {
        return;
    };
    let g = &grid.0.grid;
    let size = Vec2::new(g.nx as f32, g.ny as f32) * g.cell_size;
    // The tank's size on screen: the tank camera shows at least 1.04 tank sizes in each
    // direction of its viewport.
    let Some(viewport) = camera
        .logical_viewport_size()
        .map(|v| v * camera.target_scaling_factor().unwrap_or(1.0))
        .or_else(|| camera.physical_target_size().map(|s| s.as_vec2()))
    else {
        return;
    };
    let per_metre = (viewport / (size * 1.04)).min_element();
    let texels = target_size(size * per_metre);
    if let Projection::Orthographic(ortho) = &mut *projection {
        ortho.scaling_mode = ScalingMode::Fixed {
            width: size.x,
            height: size.y,
        };
    }
    at.translation = (size * 0.5).extend(0.0);
    if texels != target.size {
        target.size = texels;
        target.image = images.add(splat_image(texels));
        *render_target = RenderTarget::Image(target.image.clone().into());
    }
}

/// Lays the surface quad over the tank and hands it the splat image and the cuts.
fn fit_surface(
    grid: Option<Res<FluidGrid>>,
    target: Res<SplatTarget>,
    mut surface: Query<(&mut Transform, &MeshMaterial2d<LiquidMaterial>), With<LiquidSurface>>,
    mut liquids: ResMut<Assets<LiquidMaterial>>,
) {
    let (Some(grid), Ok((mut at, material))) = (grid, surface.single_mut()) else {
        return;
    };
    let state = &grid.0;
    let g = &state.grid;
    let size = Vec2::new(g.nx as f32, g.ny as f32) * g.cell_size;
    at.translation = (size * 0.5).extend(0.5);
    at.scale = size.extend(1.0);
    let d = 2.0 * state.particle_radius * SPLAT_SCALE;
    let params = Vec4::new(
        1.0 / target.size.x as f32,
        1.0 / target.size.y as f32,
        rest_weight(g.rest_density.max(1e-3), g.cell_size, d, 1.0),
        0.5 * d / g.cell_size,
    );
    let cuts = Vec4::new(SURFACE_CUT, SPRAY_CUT, 1.0 / g.nx as f32, 1.0 / g.ny as f32);
    let stale = liquids
        .get(&material.0)
        .is_some_and(|m| m.params != params || m.cuts != cuts || m.splats != target.image);
    if stale && let Some(mut m) = liquids.get_mut(&material.0) {
        m.params = params;
        m.cuts = cuts;
        m.splats = target.image.clone();
    }
}

/// The splat quads' mesh and material.
type SplatQuadsQuery<'w, 's> = Query<
    'w,
    's,
    (&'static mut Mesh2d, &'static MeshMaterial2d<SplatMaterial>),
    (With<SplatQuads>, Without<ParticleQuads>),
>;

/// Gives the splat quads the particle look's mesh and buffer (which it swaps when the count
/// outgrows them) and the kernel size.
fn sync_splats(
    grid: Option<Res<FluidGrid>>,
    particles: Query<(&Mesh2d, &MeshMaterial2d<ParticleMaterial>), With<ParticleQuads>>,
    mut splats: SplatQuadsQuery,
    particle_materials: Res<Assets<ParticleMaterial>>,
    mut splat_materials: ResMut<Assets<SplatMaterial>>,
) {
    let (Some(grid), Ok((mesh, material)), Ok((mut splat_mesh, splat_material))) =
        (grid, particles.single(), splats.single_mut())
    else {
        return;
    };
    if splat_mesh.0 != mesh.0 {
        splat_mesh.0 = mesh.0.clone();
    }
    let Some(buffer) = particle_materials
        .get(&material.0)
        .map(|m| m.particles.clone())
    else {
        return;
    };
    let quad = Vec4::new(2.0 * grid.0.particle_radius * SPLAT_SCALE, 1.0, 0.0, 0.0);
    let stale = splat_materials
        .get(&splat_material.0)
        .is_some_and(|m| m.particles != buffer || m.quad != quad);
    if stale && let Some(mut m) = splat_materials.get_mut(&splat_material.0) {
        m.particles = buffer;
        m.quad = quad;
    }
}

/// Marks an entity drawn only in one look.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct DrawnIn(pub Look);

/// Shows the entities of the chosen look and runs the splat camera only for the liquid one.
fn show_look(
    settings: Res<RenderSettings>,
    mut camera: Query<&mut Camera, With<SplatCamera>>,
    mut parts: Query<(&DrawnIn, &mut Visibility)>,
) {
    let liquid = settings.look == Look::Liquid;
    for mut camera in &mut camera {
        if camera.is_active != liquid {
            camera.is_active = liquid;
        }
    }
    for (drawn, mut visibility) in &mut parts {
        visibility.set_if_neq(if drawn.0 == settings.look {
            Visibility::Inherited
        } else {
            Visibility::Hidden
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kernel_integral_is_that_of_a_soft_disc() {
        // A hard disc of the full diameter would cover π/4 of its square; the soft edge takes
        // some of that away, the opaque core keeps most.
        let m = disc_mean();
        assert!(m > 0.4 && m < std::f32::consts::FRAC_PI_4, "{m}");
    }

    #[test]
    fn rest_weight_grows_with_density_and_kernel_area() {
        let w = rest_weight(4.0, 0.03, 0.05, 1.0);
        // Four particles per 3 cm cell under a 5 cm kernel: about 4·(0.05/0.03)²·0.5 ≈ 5.6.
        assert!((w - 4.0 * (0.05f32 / 0.03).powi(2) * disc_mean()).abs() < 1e-4);
        assert!((rest_weight(8.0, 0.03, 0.05, 1.0) - 2.0 * w).abs() < 1e-4);
        assert!((rest_weight(4.0, 0.03, 0.1, 1.0) - 4.0 * w).abs() < 1e-3);
    }

    #[test]
    fn the_splat_image_is_half_the_tank_on_screen_and_never_degenerate() {
        assert_eq!(target_size(Vec2::new(1100.0, 617.0)), UVec2::new(550, 309));
        assert_eq!(target_size(Vec2::ZERO), UVec2::splat(16));
        assert_eq!(target_size(Vec2::splat(1e6)), UVec2::splat(4096));
    }
}
