// Particles by vertex pulling: the mesh is a fixed set of quads whose vertices carry only their
// corner (xy) and their particle's index (z); position and colour come from a storage buffer
// rewritten each frame (16 bytes a particle).

#import bevy_sprite::{
    mesh2d_functions as mesh_functions,
    mesh2d_view_bindings::view,
}
#ifdef TONEMAP_IN_SHADER
#import bevy_core_pipeline::tonemapping
#endif
#ifdef SRGB_OUTPUT
#import bevy_render::color_operations::linear_to_srgb
#endif
#ifdef OKLAB_OUTPUT
#import bevy_render::color_operations::linear_rgb_to_oklab
#endif

struct GpuParticle {
    position: vec2<f32>,
    // sRGB, 8 bits a channel, red in the low byte; alpha 0 marks an unused slot.
    color: u32,
    _pad: u32,
};

// x: drawn diameter in world units.
@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> quad: vec4<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var<storage, read> particles: array<GpuParticle>;
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var disc: texture_2d<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(3) var disc_sampler: sampler;

struct Vertex {
    @builtin(instance_index) instance_index: u32,
    // xy: corner of the unit quad, z: particle index.
    @location(0) position: vec3<f32>,
    @location(2) uv: vec2<f32>,
};

struct VertexOutput {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) color: vec4<f32>,
};

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    return select(pow((c + 0.055) / 1.055, vec3(2.4)), c / 12.92, c <= vec3(0.04045));
}

@vertex
fn vertex(v: Vertex) -> VertexOutput {
    var out: VertexOutput;
    let p = particles[u32(v.position.z)];
    let color = unpack4x8unorm(p.color);
    out.uv = v.uv;
    out.color = vec4(srgb_to_linear(color.rgb), color.a);
    if color.a == 0.0 {
        // Unused slot: a degenerate triangle, never rasterised.
        out.position = vec4(0.0, 0.0, 0.0, 1.0);
        return out;
    }
    let world_from_local = mesh_functions::get_world_from_local(v.instance_index);
    let local = vec4(p.position + v.position.xy * quad.x, 0.0, 1.0);
    out.position = mesh_functions::mesh2d_position_world_to_clip(
        mesh_functions::mesh2d_position_local_to_world(world_from_local, local)
    );
    return out;
}

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
#ifdef SPLAT
    // The liquid look's splat pass, blended additively: weight in alpha, weighted linear colour
    // in rgb. quad.y is the kernel's peak weight.
    let w = quad.y * textureSample(disc, disc_sampler, in.uv).a;
    return vec4(in.color.rgb * w, w);
#else
    var color = in.color * textureSample(disc, disc_sampler, in.uv);
#ifdef TONEMAP_IN_SHADER
    color = tonemapping::tone_mapping(color, view.color_grading);
#endif
#ifdef SRGB_OUTPUT
    color = vec4(linear_to_srgb(color.rgb), color.a);
#endif
#ifdef OKLAB_OUTPUT
    color = vec4(linear_rgb_to_oklab(color.rgb), color.a);
#endif
    return color;
#endif
}
