// The surface light field of the paper's Eq. 8, drawn the paper's way: a
// depth pre-pass over every triangle, then one additive pass per (size
// group, term) into a float target holding the YCrCb (or RGB) sum, with
// depth compare Equal so each pixel gets exactly its visible triangle. By
// default one draw per group adds all its terms (the fragment sums them in
// f32) and writes the converted result straight to the output
// (fs_term_direct); the additive passes remain for fewer terms per draw.
//
// The interpolation rules are the format spec's *Rendering* section, the
// same as the CPU reference renderer (src/render/cpu.rs, src/model/mod.rs),
// done here rather than by the hardware's filter, so the textures hold each
// texel once (src/render/atlas.rs): texel taps on the triangle's lattice
// (one gather, the hypotenuse step-back folded into its weights), view taps
// clamped at the map's border and onto its stored cells (four loads), the
// eye direction computed per vertex in each element's frame and
// interpolated.
//
// Frame (group 0) comes from frame.wgsl, prepended at build time
// (src/render/gpu/shaders.rs). Keep the structs in sync with
// src/render/gpu/layout.rs.


struct Group {
    // Texels per side.
    s: u32,
    // Pages: chroma layer = term * pages + page.
    pages: u32,
    // 1 / the atlas's width and height, in texels (for gathers).
    texel: vec2<f32>,
}

struct Triangle {
    v: array<u32, 3>,
    // Per slot, the element (NONE for none, or for one repeating an earlier slot).
    e: array<u32, 3>,
    // Per slot, its patch's rectangle's top-left texel (x | turned << 15 |
    // y << 16) and page: computed on the CPU, so no fragment divides
    // (software rasterisers divide lane by lane).
    origin: array<u32, 3>,
    page: array<u32, 3>,
    _pad: array<u32, 4>,
}

struct Element {
    x: vec4<f32>,
    y: vec4<f32>,
    // View strip: top-left x, y, page.
    cell: vec4<u32>,
}

// One element's chroma record in a term with chroma: per channel (Cr, Cb),
// a stored byte q (the texture's q / 255) reads as bias + scale * q / 255,
// as (surface scale, surface bias, view scale, view bias); a channel
// without the term has zeros. Then its chroma view map among the term's
// distinct ones: its strip's top-left texel (x | y << 16) and page.
struct ChromaScale {
    cr: vec4<f32>,
    cb: vec4<f32>,
    cell: vec4<u32>,
}

const NONE: u32 = 0xffffffffu;

// The model: written once, at the geometry (buffers) and per term (view maps).
@group(1) @binding(0) var<storage, read> positions: array<vec4<f32>>;
@group(1) @binding(1) var<storage, read> triangles: array<Triangle>;
@group(1) @binding(2) var<storage, read> elements: array<Element>;
// The maps at 8 bits: R8 luma (channel 0), RG8 chroma (channels 1, 2) with
// layers only for the term slots that have chroma.
@group(1) @binding(3) var view_luma: texture_2d_array<f32>;
// Per view-map row v: the first stored cell's column lo (the last is
// view_res - 1 - lo) and that cell's column and row in a strip.
@group(1) @binding(4) var<storage, read> view_rows: array<vec4<u32>>;
@group(1) @binding(5) var view_chroma: texture_2d_array<f32>;
// Per term and element (t * elements + e), luma's (surface scale, surface
// bias, view scale, view bias), zeros without the term.
@group(1) @binding(6) var<storage, read> scales: array<vec4<f32>>;
// The same index for the terms with chroma (t < frame.chroma_terms).
@group(1) @binding(7) var<storage, read> chroma_scales: array<ChromaScale>;
// Nearest, clamp to edge: gathers read a surface tap's four texels at once.
@group(1) @binding(8) var gather_sampler: sampler;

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
    // Per slot: its patch's top-left texel (as Triangle.origin, NONE for no
    // element), its first surface layer, its view strip's top-left texel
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

// Where view-map cell (u, v) lies in a strip, given row v's entry (lo, and
// the strip column and row of cell (lo, v)): clamped onto the row's stored
// cells (the spec's expansion of a disc), then along the strip, wrapping at
// most once (a row has at most n cells), so no fragment divides.
fn strip_place(n: u32, u: u32, row: vec4<u32>) -> vec2<i32> {
    let x = row.y + clamp(u, row.x, n - 1u - row.x) - row.x;
    return vec2<i32>(select(vec2<u32>(x, row.z), vec2<u32>(x - n, row.z + 1u), x >= n));
}

// A strip's top-left texel from its packed x | y << 16.
fn strip_origin(o: u32) -> vec2<i32> {
    return vec2<i32>(i32(o & 0xffffu), i32(o >> 16u));
}

// Four 8-bit taps of one layer, weighted (written out: software
// rasterisers keep small arrays indexed in a loop in memory).
fn taps_r(t: texture_2d_array<f32>, c: array<vec2<i32>, 4>, layer: u32, w: vec4<f32>) -> f32 {
    return dot(w, vec4<f32>(
        textureLoad(t, c[0], layer, 0).x,
        textureLoad(t, c[1], layer, 0).x,
        textureLoad(t, c[2], layer, 0).x,
        textureLoad(t, c[3], layer, 0).x,
    ));
}

fn taps_rg(t: texture_2d_array<f32>, c: array<vec2<i32>, 4>, layer: u32, w: vec4<f32>) -> vec2<f32> {
    return w.x * textureLoad(t, c[0], layer, 0).xy + w.y * textureLoad(t, c[1], layer, 0).xy
        + w.z * textureLoad(t, c[2], layer, 0).xy + w.w * textureLoad(t, c[3], layer, 0).xy;
}

// Terms [in.term, last) of Eq. 8, summed over the triangle's three elements.
fn terms_sum(in: Varyings) -> vec3<f32> {
    let s = group.s;
    let sf = f32(s);
    // The spec's four surface taps, the same lattice texels in every slot.
    let x = clamp(in.b.x * sf - 0.5, 0.0, sf - 1.0);
    let y = clamp(in.b.y * sf - 0.5, 0.0, sf - 1.0);
    let i0 = u32(floor(x));
    let j0 = u32(floor(y));
    let f = x - f32(i0);
    let g = y - f32(j0);
    let sw = vec4<f32>((1.0 - f) * (1.0 - g), f * (1.0 - g), (1.0 - f) * g, f * g);
    // The four taps are the lattice texels (i0 | i0 + 1, j0 | j0 + 1), one
    // gather's footprint; the only one the step-back moves with a weight
    // (i0 + j0 = s - 2) is the far corner, onto the tap beside it. (At
    // i0 + j0 = s - 1, x + y <= s - 1 leaves only the near corner a weight.)
    let far = i0 + j0 + 2u > s - 1u;
    let to01 = select(0.0, sw.w, far && i0 >= j0);
    let to10 = select(0.0, sw.w, far && i0 < j0);
    let e = vec4<f32>(sw.x, sw.y + to10, sw.z + to01, select(sw.w, 0.0, far));
    var views = array<vec2<f32>, 3>(in.view0, in.view1, in.view2);
    var slots = array<vec4<u32>, 3>(in.slot0, in.slot1, in.slot2);
    var elems = array<u32, 3>(in.elem.x, in.elem.y, in.elem.z);
    var pages = array<u32, 3>(in.pages.x, in.pages.y, in.pages.z);
    let last = min(in.term + max(frame.batch, 1u), frame.terms);
    let n = frame.view_res;
    let nf = f32(n);
    var sum = vec3<f32>(0.0);
    for (var k = 0u; k < 3u; k++) {
        let q = slots[k];
        if q.x == NONE {
            continue;
        }
        // The footprint's shared corner and each gathered component's
        // weight (gather order: (u0, v1), (u1, v1), (u1, v0), (u0, v0)); a
        // turned patch has its lattice mirrored in both axes.
        let o = vec2<f32>(f32(q.x & 0xfffu), f32(q.x >> 16u));
        let turned = (q.x & 0x8000u) != 0u;
        let corner = select(
            o + vec2<f32>(f32(i0 + 1u), f32(j0 + 1u)),
            o + vec2<f32>(sf - 1.0 - f32(i0), sf - f32(j0)),
            turned,
        );
        let guv = corner * group.texel;
        let gw = select(vec4<f32>(e.z, e.w, e.y, e.x), vec4<f32>(e.y, e.x, e.z, e.w), turned);
        // The view taps, clamped at the border.
        let uv = views[k];
        let vx = clamp(uv.x * nf - 0.5, 0.0, nf - 1.0);
        let vy = clamp(uv.y * nf - 0.5, 0.0, nf - 1.0);
        let u0 = u32(floor(vx));
        let v0 = u32(floor(vy));
        let u1 = min(u0 + 1u, n - 1u);
        let v1 = min(v0 + 1u, n - 1u);
        let al = vx - f32(u0);
        let be = vy - f32(v0);
        let vw = vec4<f32>((1.0 - al) * (1.0 - be), al * (1.0 - be), (1.0 - al) * be, al * be);
        let row0 = view_rows[v0];
        let row1 = view_rows[v1];
        let place = array<vec2<i32>, 4>(
            strip_place(n, u0, row0),
            strip_place(n, u1, row0),
            strip_place(n, u0, row1),
            strip_place(n, u1, row1),
        );
        let strip = strip_origin(q.z);
        let vt = array<vec2<i32>, 4>(strip + place[0], strip + place[1], strip + place[2], strip + place[3]);
        let spage = pages[k];
        for (var t = in.term; t < last; t++) {
            let at = t * frame.elements + elems[k];
            let qs = dot(gw, textureGather(0, surface_luma, gather_sampler, guv, q.y + t));
            let qv = taps_r(view_luma, vt, q.w + t, vw);
            let y = scales[at];
            sum.x += (y.y + y.x * qs) * (y.w + y.z * qv);
            if t < frame.chroma_terms {
                let m = &chroma_scales[at];
                let cc = (*m).cell;
                let co = strip_origin(cc.x);
                let ct = array<vec2<i32>, 4>(co + place[0], co + place[1], co + place[2], co + place[3]);
                let lc = t * group.pages + spage;
                let sc = vec2<f32>(
                    dot(gw, textureGather(0, surface_chroma, gather_sampler, guv, lc)),
                    dot(gw, textureGather(1, surface_chroma, gather_sampler, guv, lc)),
                );
                let vc = taps_rg(view_chroma, ct, t * frame.view_pages + cc.y, vw);
                let cr = (*m).cr;
                let cb = (*m).cb;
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
