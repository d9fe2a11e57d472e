// Instanced unit primitives lit by a key light and a fill light (Lambert) plus ambient, with a
// per-instance colour. `shade` must match `gpu::shade` in Rust.

struct EyeUniform {
    // Clip from world, column-major.
    clip_from_world: mat4x4<f32>,
    // Unit vector towards the key light, world frame (w unused).
    to_light: vec4<f32>,
    // Unit vector towards the fill light, world frame (w unused).
    to_fill: vec4<f32>,
};

@group(0) @binding(0) var<uniform> eye: EyeUniform;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
};

struct InstanceIn {
    @location(2) rot0: vec4<f32>,
    @location(3) rot1: vec4<f32>,
    @location(4) rot2: vec4<f32>,
    @location(5) translation: vec4<f32>,
    @location(6) scale: vec4<f32>,
    @location(7) color: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec3<f32>,
};

@vertex
fn vs_main(v: VertexIn, i: InstanceIn) -> VertexOut {
    let world_from_part = mat3x3<f32>(i.rot0.xyz, i.rot1.xyz, i.rot2.xyz);
    let p_in_world = world_from_part * (v.position * i.scale.xyz) + i.translation.xyz;
    // Normals of a non-uniformly scaled mesh transform with the inverse scale.
    let n_in_world = world_from_part * (v.normal / i.scale.xyz);
    var out: VertexOut;
    out.clip = eye.clip_from_world * vec4<f32>(p_in_world, 1.0);
    out.normal = n_in_world;
    out.color = i.color.rgb;
    return out;
}

@fragment
fn fs_main(f: VertexOut) -> @location(0) vec4<f32> {
    let n = normalize(f.normal);
    let key = max(dot(n, eye.to_light.xyz), 0.0);
    let fill = max(dot(n, eye.to_fill.xyz), 0.0);
    return vec4<f32>(f.color * (0.3 + 0.55 * key + 0.25 * fill), 1.0);
}
