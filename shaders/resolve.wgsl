// The last pass: the accumulated YCrCb (or RGB) sum to linear RGB. A float
// target gets linear RGB with alpha = coverage (for `lfm render`, which
// encodes sRGB and compares with photos exactly as `lfm eval` does); a
// display target (an sRGB view) gets clamped linear RGB over the
// background, and the hardware encodes sRGB.
//
// Frame (group 0) comes from frame.wgsl, prepended at build time.


@group(1) @binding(0) var accumulated: texture_2d<f32>;

@vertex
fn vs_fullscreen(@builtin(vertex_index) vi: u32) -> @builtin(position) vec4<f32> {
    // One triangle covering the viewport.
    let x = f32((vi << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(vi & 2u) * 2.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}

@fragment
fn fs_resolve(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let a = textureLoad(accumulated, vec2<u32>(pos.xy), 0);
    // With no terms the sum is zero: black in a float target (as the CPU
    // renders K = 0), the background on a display, until term 1 arrives.
    let covered = a.w > 0.5;
    var rgb = a.xyz;
    if frame.colour == 0u {
        rgb = ycrcb_to_rgb(rgb);
    }
    if frame.mode == 0u {
        return select(vec4<f32>(0.0), finish(rgb), covered);
    }
    // Before term 1, the coarse level (alpha 2) where the archive has one.
    let lit = covered && (frame.terms > 0u || a.w > 1.5);
    return select(frame.background, finish(rgb), lit);
}
