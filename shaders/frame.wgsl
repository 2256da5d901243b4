// The per-frame uniform both passes read, prepended to light_field.wgsl
// and resolve.wgsl (src/render/gpu/shaders.rs). Keep in sync with
// FrameUniform in src/render/gpu/layout.rs.

struct Frame {
    clip_from_world: mat4x4<f32>,
    eye: vec4<f32>,
    background: vec4<f32>,
    // Layers each page holds (one per term slot): layer = page * layers + term.
    layers: u32,
    // View maps are view_res × view_res.
    view_res: u32,
    // 1 / the view atlas's width and height, in texels.
    view_texel: vec2<f32>,
    // 0: YCrCb, 1: RGB.
    colour: u32,
    // 0: float output (linear, alpha = coverage); 1: display (background filled).
    mode: u32,
    // Terms drawn; 0 shows the background only.
    terms: u32,
    // Terms one draw adds, from its instance index on (1: the paper's one
    // pass per term; more: the same sum with the taps computed once).
    batch: u32,
}

@group(0) @binding(0) var<uniform> frame: Frame;
