// The per-frame uniform both passes read, prepended to light_field.wgsl
// and resolve.wgsl (src/render/gpu/shaders.rs). Keep in sync with
// FrameUniform in src/render/gpu/layout.rs.

struct Frame {
    clip_from_world: mat4x4<f32>,
    eye: vec4<f32>,
    background: vec4<f32>,
    // Layers each page holds (one per term slot): layer = page * layers + term.
    layers: u32,
    // View maps are view_res × view_res; a view strip is view_res wide.
    view_res: u32,
    // 0: YCrCb, 1: RGB.
    colour: u32,
    // 0: float output (linear, alpha = coverage); 1: display (background filled).
    mode: u32,
    // Terms drawn; 0 shows the background only.
    terms: u32,
    // Terms one draw adds, from its instance index on (1: the paper's one
    // pass per term; more: the same sum with the taps computed once).
    batch: u32,
    // Term slots whose chroma textures are uploaded, from the first.
    chroma_terms: u32,
    // View pages: chroma view layer = term * view_pages + page.
    view_pages: u32,
    // Elements: the scales of element e in term t are scales[t * elements + e].
    elements: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> frame: Frame;

// BT.601 weights, the inverse of the encoder's transform (model::ycrcb_to_rgb).
fn ycrcb_to_rgb(c: vec3<f32>) -> vec3<f32> {
    let r = c.x + c.y * (0.701 / 0.5);
    let b = c.x + c.z * (0.886 / 0.5);
    let g = (c.x - 0.299 * r - 0.114 * b) / 0.587;
    return vec3<f32>(r, g, b);
}

// A covered pixel's final value from its linear RGB: as is in a float
// target (alpha = coverage), clamped on a display (whose sRGB view
// encodes it).
fn finish(rgb: vec3<f32>) -> vec4<f32> {
    if frame.mode == 0u {
        return vec4<f32>(rgb, 1.0);
    }
    return vec4<f32>(clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}
