// The liquid look's surface pass: reads the splat image (rgb: Σ w·colour in linear light,
// a: Σ w), smooths it, and cuts it at a share of the weight of water at rest. See liquid.rs.

#import bevy_sprite::{
    mesh2d_vertex_output::VertexOutput,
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

// xy: one texel in uv units, z: the summed weight of water at rest.
@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> params: vec4<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var splats: texture_2d<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var splat_sampler: sampler;
// x: the surface cut, y: the spray cut, both as shares of the rest weight.
@group(#{MATERIAL_BIND_GROUP}) @binding(3) var<uniform> cuts: vec4<f32>;

fn at(uv: vec2<f32>, dx: f32, dy: f32) -> vec4<f32> {
    // Level 0 explicitly: no derivatives, so sampling inside branches is well defined.
    return textureSampleLevel(splats, splat_sampler, uv + vec2(dx, dy) * params.xy, 0.0);
}

// A 3×3 tent filter over bilinear samples 1.5 texels apart: a blur of about three texels.
fn blurred(uv: vec2<f32>) -> vec4<f32> {
    let k = 1.5;
    let sides = at(uv, -k, 0.0) + at(uv, k, 0.0) + at(uv, 0.0, -k) + at(uv, 0.0, k);
    let corners = at(uv, -k, -k) + at(uv, k, -k) + at(uv, -k, k) + at(uv, k, k);
    return (4.0 * at(uv, 0.0, 0.0) + 2.0 * sides + corners) / 16.0;
}

@fragment
fn fragment(mesh: VertexOutput) -> @location(0) vec4<f32> {
    let uv = mesh.uv;
    // The tank's inside in uv (v runs down from the open top to the floor); walls are drawn
    // by the tank outline, not as water.
    let lo = cuts.zw;
    let hi = vec2(1.0) - cuts.zw;
    let outside = uv.x < lo.x || uv.x > hi.x || uv.y > hi.y;
    // No water lies beyond the walls, so next to them the field would fall to half and draw a
    // false surface along the floor. Mirrored samples add what mirrored particles would: the
    // kernel is symmetric, so f(mirror(x)) = Σ K(x − mirror(p)).
    var field = blurred(uv);
    let reach = params.w * cuts.zw;
    let near_left = uv.x - lo.x < reach.x;
    let near_right = hi.x - uv.x < reach.x;
    let near_floor = hi.y - uv.y < reach.y;
    var mx = uv.x;
    if near_left {
        mx = 2.0 * lo.x - uv.x;
    } else if near_right {
        mx = 2.0 * hi.x - uv.x;
    }
    let my = 2.0 * hi.y - uv.y;
    let side = select(0.0, 1.0, near_left || near_right);
    let floor = select(0.0, 1.0, near_floor);
    field += side * blurred(vec2(mx, uv.y)) + floor * blurred(vec2(uv.x, my)) + side * floor * blurred(vec2(mx, my));
    let l = at(uv, -1.5, 0.0);
    let r = at(uv, 1.5, 0.0);
    let u = at(uv, 0.0, -1.5);
    let d = at(uv, 0.0, 1.5);
    let rest = max(params.z, 1e-6);
    let w = field.a / rest;
    let surface = cuts.x;
    let spray = cuts.y;
    if w < spray || outside {
        discard;
    }
    let foam = vec3(0.92, 0.96, 1.0);
    var color: vec4<f32>;
    if w < surface {
        // Isolated particles and thin sheets: spray, fading out with the weight.
        let a = smoothstep(spray, surface, w);
        color = vec4(foam, 0.25 + 0.6 * a);
    } else {
        let base = field.rgb / max(field.a, 1e-6);
        // The field as a height: its gradient gives a normal that lights the rim of the body,
        // brightest along the surface line, where the field falls off. Inside, where the field
        // only ripples with the particle lattice, the light fades out so the body reads flat.
        let rim = 1.0 - smoothstep(surface + 0.1, surface + 0.45, w);
        let grad = vec2(r.a - l.a, d.a - u.a) / rest * rim;
        let n = normalize(vec3(-grad * 1.2, 1.0));
        // uv runs downwards: light from the upper left.
        let light = normalize(vec3(-0.35, -0.6, 1.0));
        let diffuse = 0.85 + 0.15 * dot(n, light);
        let spec = pow(max(dot(reflect(-light, n), vec3(0.0, 0.0, 1.0)), 0.0), 16.0) * 0.3 * rim;
        // A foam line just inside the cut, thin and fading inwards.
        let edge = 1.0 - smoothstep(surface, surface + 0.25, w);
        let rgb = mix(base * diffuse, foam, 0.6 * edge) + vec3(spec);
        // Antialiased cut.
        let a = smoothstep(surface, surface + 0.04, w);
        color = vec4(rgb, max(a, 0.85));
    }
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
}
