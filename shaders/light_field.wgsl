// The surface light field of the paper's Eq. 8, drawn the paper's way: a
// depth pre-pass over every triangle, then one additive pass per (size
// group, term) into a float target holding the YCrCb (or RGB) sum, with
// depth compare Equal so each pixel gets exactly its visible triangle. By
// default one draw per group adds all its terms (the fragment sums them in
// f32) and writes the converted result straight to the output
// (fs_term_direct); the additive passes remain for fewer terms per draw.
//
// The interpolation rules are the format spec's *Rendering* section, the
// same as the CPU reference renderer (src/render/cpu.rs, src/model/mod.rs):
// texel taps clamped to the triangle's half of its square with the
// hypotenuse step-back, view taps clamped at the map's border, the eye
// direction computed per vertex in each element's frame and interpolated.
//
// Frame (group 0) comes from frame.wgsl, prepended at build time
// (src/render/gpu/shaders.rs). Keep the structs in sync with
// src/render/gpu/layout.rs.


struct Group {
    // Texels per side.
    s: u32,
    // Pages: chroma layer = term * pages + page.
    pages: u32,
    // 1 / the atlas's width and height, in texels.
    texel: vec2<f32>,
}

struct Triangle {
    v: array<u32, 3>,
    // Per slot, the element (NONE for none, or for one repeating an earlier slot).
    e: array<u32, 3>,
    // Per slot, its square's top-left texel (x | y << 16) and page: computed
    // on the CPU, so no fragment divides (software rasterisers divide lane
    // by lane).
    origin: array<u32, 3>,
    page: array<u32, 3>,
    _pad: array<u32, 4>,
}

struct Element {
    x: vec4<f32>,
    y: vec4<f32>,
    // View cell: top-left x, y, page.
    cell: vec4<u32>,
}

// One element's maps in one term, per channel (Y, Cr, Cb): a stored byte q
// (the texture's q / 255) reads as bias + scale * q / 255, as (surface
// scale, surface bias, view scale, view bias); a channel without the term
// has zeros. Channel-major, so a term without chroma reads one vec4.
struct MapScale {
    channel: array<vec4<f32>, 3>,
    // The element's chroma view map among the term's distinct ones: its
    // cell's top-left texel (x | y << 16) and page.
    chroma_cell: vec4<u32>,
}

const NONE: u32 = 0xffffffffu;

// The model: written once, at the geometry (buffers) and per term (view maps).
@group(1) @binding(0) var<storage, read> positions: array<vec4<f32>>;
@group(1) @binding(1) var<storage, read> triangles: array<Triangle>;
@group(1) @binding(2) var<storage, read> elements: array<Element>;
// The maps at 8 bits: R8 luma (channel 0), RG8 chroma (channels 1, 2) with
// layers only for the term slots that have chroma.
@group(1) @binding(3) var view_luma: texture_2d_array<f32>;
// Bilinear, clamp to edge. Each surface square's unused half holds the
// texels the spec's step-back would read, and every coordinate is clamped
// to its square's or cell's texel centres first, so the filter's four taps
// are exactly the spec's (src/render/gpu/upload.rs fills the squares).
@group(1) @binding(4) var maps_sampler: sampler;
@group(1) @binding(5) var view_chroma: texture_2d_array<f32>;
@group(1) @binding(6) var<storage, read> scales: array<MapScale>;

// One size group.
@group(2) @binding(0) var<uniform> group: Group;
@group(2) @binding(1) var surface_luma: texture_2d_array<f32>;
@group(2) @binding(2) var surface_chroma: texture_2d_array<f32>;

struct Varyings {
    @builtin(position) @invariant clip: vec4<f32>,
    @location(1) @interpolate(flat) term: u32,
    // Barycentrics (b1, b2), perspective-correct like a ray hit's.
    @location(2) b: vec2<f32>,
    @location(3) view0: vec2<f32>,
    @location(4) view1: vec2<f32>,
    @location(5) view2: vec2<f32>,
    // The coarse level's linear RGB at this point, w = 1 where there is one.
    @location(6) coarse: vec4<f32>,
    // Per slot: its square's top-left texel (x | y << 16, NONE for no
    // element), its first surface layer, its view cell's top-left texel
    // (x | y << 16) and first view layer. Looked up once per vertex, so no
    // fragment reads the storage buffers (a software rasteriser gathers
    // them lane by lane).
    @location(7) @interpolate(flat) slot0: vec4<u32>,
    @location(8) @interpolate(flat) slot1: vec4<u32>,
    @location(9) @interpolate(flat) slot2: vec4<u32>,
    // Per slot: the element (its scales' index in term 0) and its square's
    // page, for the chroma layers.
    @location(10) @interpolate(flat) elem: vec3<u32>,
    @location(11) @interpolate(flat) pages: vec3<u32>,
}

fn srgb_to_linear(v: f32) -> f32 {
    return select(pow((v + 0.055) / 1.055, 2.4), v / 12.92, v <= 0.04045);
}

// View-map coordinates of unit direction d in element e's frame (Eq. 4).
fn view_coords(e: u32, d: vec3<f32>) -> vec2<f32> {
    if e == NONE {
        return vec2<f32>(0.0);
    }
    let el = elements[e];
    return vec2<f32>((dot(d, el.x.xyz) + 1.0) * 0.5, (dot(d, el.y.xyz) + 1.0) * 0.5);
}

// Slot k's flat record (see Varyings).
fn slot_record(tri: Triangle, k: u32) -> vec4<u32> {
    let e = tri.e[k];
    if e == NONE {
        return vec4<u32>(NONE, 0u, 0u, 0u);
    }
    let cell = elements[e].cell;
    return vec4<u32>(tri.origin[k], tri.page[k] * frame.layers, cell.x | (cell.y << 16u), cell.z * frame.layers);
}

// Triangles are drawn unindexed, three vertices each, in group order; the
// instance index is the term.
@vertex
fn vs_main(@builtin(vertex_index) vi: u32, @builtin(instance_index) term: u32) -> Varyings {
    let t = vi / 3u;
    let c = vi % 3u;
    let tri = triangles[t];
    let p = positions[tri.v[c]].xyz;
    var out: Varyings;
    out.clip = frame.clip_from_world * vec4<f32>(p, 1.0);
    out.term = term;
    out.b = vec2<f32>(select(0.0, 1.0, c == 1u), select(0.0, 1.0, c == 2u));
    // The eye direction at this vertex, zero when the eye sits on it.
    let to_eye = frame.eye.xyz - p;
    let len = length(to_eye);
    let d = select(vec3<f32>(0.0), to_eye / len, len > 0.0);
    out.view0 = view_coords(tri.e[0], d);
    out.view1 = view_coords(tri.e[1], d);
    out.view2 = view_coords(tri.e[2], d);
    out.slot0 = slot_record(tri, 0u);
    out.slot1 = slot_record(tri, 1u);
    out.slot2 = slot_record(tri, 2u);
    out.elem = vec3<u32>(tri.e[0], tri.e[1], tri.e[2]);
    out.pages = vec3<u32>(tri.page[0], tri.page[1], tri.page[2]);
    let bits = bitcast<u32>(positions[tri.v[c]].w);
    let srgb = vec3<f32>(f32(bits & 0xffu), f32((bits >> 8u) & 0xffu), f32((bits >> 16u) & 0xffu)) / 255.0;
    out.coarse = vec4<f32>(
        srgb_to_linear(srgb.x),
        srgb_to_linear(srgb.y),
        srgb_to_linear(srgb.z),
        f32((bits >> 24u) & 1u),
    );
    return out;
}

// The pre-pass marks covered pixels (alpha 1) and lays down depth. Before
// term 1 it writes the coarse level where the archive has one, marking it
// with alpha 2 so the resolve shows it instead of the background.
@fragment
fn fs_depth(in: Varyings) -> @location(0) vec4<f32> {
    if frame.terms > 0u || in.coarse.w < 0.5 {
        return vec4<f32>(0.0, 0.0, 0.0, 1.0);
    }
    var c = in.coarse.xyz;
    if frame.colour == 0u {
        // Linear RGB to YCrCb (BT.601), which the resolve inverts.
        let y = dot(c, vec3<f32>(0.299, 0.587, 0.114));
        c = vec3<f32>(y, (c.x - y) / 1.402, (c.z - y) / 1.772);
    }
    return vec4<f32>(c, 2.0);
}

// The direct path's pre-pass: depth only (its colour writes are masked).
@fragment
fn fs_depth_only() -> @location(0) vec4<f32> {
    return vec4<f32>(0.0);
}

// Before term 1 with no resolve pass: the coarse level written straight to
// the output; without one, black in a float target (covered) and the
// background on a display, as the resolve gives them.
@fragment
fn fs_coarse_direct(in: Varyings) -> @location(0) vec4<f32> {
    if in.coarse.w < 0.5 {
        return select(vec4<f32>(0.0, 0.0, 0.0, 1.0), frame.background, frame.mode == 1u);
    }
    return finish(in.coarse.xyz);
}

// Terms [in.term, last) of Eq. 8, summed over the triangle's three elements.
fn terms_sum(in: Varyings) -> vec3<f32> {
    let sf = f32(group.s);
    // Texel-centre coordinates within the square, clamped to its texels.
    let x = clamp(in.b.x * sf - 0.5, 0.0, sf - 1.0);
    let y = clamp(in.b.y * sf - 0.5, 0.0, sf - 1.0);
    var views = array<vec2<f32>, 3>(in.view0, in.view1, in.view2);
    var slots = array<vec4<u32>, 3>(in.slot0, in.slot1, in.slot2);
    var elems = array<u32, 3>(in.elem.x, in.elem.y, in.elem.z);
    var pages = array<u32, 3>(in.pages.x, in.pages.y, in.pages.z);
    let last = min(in.term + max(frame.batch, 1u), frame.terms);
    let nf = f32(frame.view_res);
    var sum = vec3<f32>(0.0);
    for (var k = 0u; k < 3u; k++) {
        let q = slots[k];
        if q.x == NONE {
            continue;
        }
        // The slot's square in the surface atlas.
        let o = vec2<f32>(f32(q.x & 0xffffu), f32(q.x >> 16u));
        let suv = (o + vec2<f32>(x, y) + 0.5) * group.texel;
        // The element's view cell, its coordinates clamped at the border.
        let uv = views[k];
        let vx = clamp(uv.x * nf - 0.5, 0.0, nf - 1.0);
        let vy = clamp(uv.y * nf - 0.5, 0.0, nf - 1.0);
        let cell = vec2<f32>(f32(q.z & 0xffffu), f32(q.z >> 16u));
        let vuv = (cell + vec2<f32>(vx, vy) + 0.5) * frame.view_texel;
        let spage = pages[k];
        for (var t = in.term; t < last; t++) {
            let m = &scales[t * frame.elements + elems[k]];
            let y = (*m).channel[0];
            let ys = y.y + y.x * textureSampleLevel(surface_luma, maps_sampler, suv, q.y + t, 0.0).x;
            let yv = y.w + y.z * textureSampleLevel(view_luma, maps_sampler, vuv, q.w + t, 0.0).x;
            sum.x += ys * yv;
            if t < frame.chroma_terms {
                let sc = textureSampleLevel(surface_chroma, maps_sampler, suv, t * group.pages + spage, 0.0).xy;
                let cc = (*m).chroma_cell;
                let ccell = vec2<f32>(f32(cc.x & 0xffffu), f32(cc.x >> 16u));
                let cuv = (ccell + vec2<f32>(vx, vy) + 0.5) * frame.chroma_view_texel;
                let vc = textureSampleLevel(view_chroma, maps_sampler, cuv, t * frame.view_pages + cc.y, 0.0).xy;
                let cr = (*m).channel[1];
                let cb = (*m).channel[2];
                sum.y += (cr.y + cr.x * sc.x) * (cr.w + cr.z * vc.x);
                sum.z += (cb.y + cb.x * sc.y) * (cb.w + cb.z * vc.y);
            }
        }
    }
    return sum;
}

// One additive pass: the sum into the float accumulation target, which the
// resolve converts.
@fragment
fn fs_term(in: Varyings) -> @location(0) vec4<f32> {
    return vec4<f32>(terms_sum(in), 0.0);
}

// Every term in one draw per group (each pixel is written once, by its
// visible triangle): the sum converted and written straight to the output,
// with no accumulation target or resolve pass.
@fragment
fn fs_term_direct(in: Varyings) -> @location(0) vec4<f32> {
    var c = terms_sum(in);
    if frame.colour == 0u {
        c = ycrcb_to_rgb(c);
    }
    return finish(c);
}
