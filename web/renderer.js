// WebGL2 renderer of the spec's *Rendering* rules (Eq. 8), the same rules as
// the CPU reference renderer and the native wgpu one (shaders/light_field.wgsl),
// each tap done here with four texelFetch (the textures hold each texel once,
// model.js): bilinear surface taps on the triangle's lattice with the
// hypotenuse step-back, bilinear view taps clamped to the map's border and
// onto its stored cells, the eye direction per vertex in each element's
// frame, interpolated perspective-correctly like the barycentrics.
//
// One draw per size group: the fragment shader sums the first K term slots
// of the pixel's triangle's elements and writes sRGB, with an ordinary depth
// test. (The native renderer accumulates one pass per term into a float
// target, the paper's texture-sorted loop; summing in the shader gives the
// same value per pixel and needs no float render target, which WebGL2 has
// only as an extension.) The maps are 8-bit textures, each map's scale and
// bias applied after the taps from a record texture (model.js). Luma
// textures are allocated once, at the geometry, and filled per term with
// texSubImage3D; the chroma ones grow as terms with chroma arrive.

import { FLOATS, INTS, RECORD_ROW } from './model.js';

const VS = `#version 300 es
precision highp float;
precision highp int;
uniform mat4 u_clip;
uniform vec3 u_eye;
uniform highp sampler2D u_elements;
layout(location = 0) in vec3 a_pos;
layout(location = 1) in float a_corner;
layout(location = 2) in vec4 a_sq0;
layout(location = 3) in vec4 a_sq1;
layout(location = 4) in vec4 a_sq2;
layout(location = 5) in ivec4 a_elem;
layout(location = 6) in vec3 a_coarse;
out vec2 v_b;
out vec2 v_view0;
out vec2 v_view1;
out vec2 v_view2;
out vec3 v_coarse;
flat out ivec4 v_elem;
flat out vec4 v_sq0;
flat out vec4 v_sq1;
flat out vec4 v_sq2;
flat out vec3 v_cell0;
flat out vec3 v_cell1;
flat out vec3 v_cell2;

vec4 element(int e, int k) {
  int i = 3 * e + k;
  return texelFetch(u_elements, ivec2(i % 1024, i / 1024), 0);
}
// View-map coordinates of direction d in element e's frame (Eq. 4).
vec2 viewCoords(int e, vec3 d) {
  if (e < 0) return vec2(0.0);
  return vec2((dot(d, element(e, 0).xyz) + 1.0) * 0.5, (dot(d, element(e, 1).xyz) + 1.0) * 0.5);
}
vec3 cellOf(int e) {
  return e < 0 ? vec3(0.0) : element(e, 2).xyz;
}
void main() {
  vec4 clip = u_clip * vec4(a_pos, 1.0);
  // The matrix maps depth to [0, 1] as wgpu's does; GL's clip z is [-w, w].
  gl_Position = vec4(clip.xy, 2.0 * clip.z - clip.w, clip.w);
  int c = int(a_corner + 0.5);
  v_b = vec2(c == 1 ? 1.0 : 0.0, c == 2 ? 1.0 : 0.0);
  vec3 toEye = u_eye - a_pos;
  float len = length(toEye);
  vec3 d = len > 0.0 ? toEye / len : vec3(0.0);
  v_view0 = viewCoords(a_elem.x, d);
  v_view1 = viewCoords(a_elem.y, d);
  v_view2 = viewCoords(a_elem.z, d);
  v_cell0 = cellOf(a_elem.x);
  v_cell1 = cellOf(a_elem.y);
  v_cell2 = cellOf(a_elem.z);
  v_elem = a_elem;
  v_sq0 = a_sq0;
  v_sq1 = a_sq1;
  v_sq2 = a_sq2;
  v_coarse = a_coarse;
}`;

const FS = `#version 300 es
precision highp float;
precision highp int;
precision highp sampler2DArray;
precision highp sampler2D;
uniform sampler2DArray u_surfY;
uniform sampler2DArray u_surfC;
uniform sampler2DArray u_viewY;
uniform sampler2DArray u_viewC;
uniform sampler2D u_surfRecY; // RG32F: Y scale, bias per triangle slot
uniform sampler2D u_viewRecY; // RG32F: Y scale, bias per element
uniform sampler2D u_surfRecC; // RGBA32F, per chroma slot: Cr scale, bias, Cb scale, bias
uniform sampler2D u_viewRecC; // RGBA32F, per chroma slot: chroma strip, Cr scale, bias, Cb scale | Cb bias
uniform sampler2D u_termChroma; // R32F: each term's chroma slot, or -1
uniform sampler2D u_viewCells; // per view-map row v: lo(v), the strip column and row of cell (lo, v)
uniform int u_s;
uniform int u_viewRes;
uniform int u_strip;
uniform int u_slots;
uniform int u_chromaSlots;
uniform int u_chromaCols;
uniform int u_chromaRows;
uniform int u_surfRows;
uniform int u_viewRows;
uniform int u_viewChromaRows;
uniform int u_terms;
uniform int u_coarse;
uniform int u_colour;
in vec2 v_b;
in vec2 v_view0;
in vec2 v_view1;
in vec2 v_view2;
in vec3 v_coarse;
flat in ivec4 v_elem;
flat in vec4 v_sq0;
flat in vec4 v_sq1;
flat in vec4 v_sq2;
flat in vec3 v_cell0;
flat in vec3 v_cell1;
flat in vec3 v_cell2;
out vec4 outColour;

float srgb(float v) {
  return v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
}
// Texel i of term t's block of records (rows of ${RECORD_ROW}).
vec4 record(sampler2D tex, int rows, int t, int i) {
  return texelFetch(tex, ivec2(i % ${RECORD_ROW}, t * rows + i / ${RECORD_ROW}), 0);
}
// The spec's surface tap (i, j) stepped back onto the triangle, the larger
// index first, in closed form (model.js stepBack is the spec's loop): e steps
// all go to i while it stays the larger, all to j while j stays larger, and
// otherwise they end balanced, i = ⌊(s − 1) / 2⌋.
ivec2 stepBack(int i, int j) {
  int S = u_s - 1;
  i = min(i, S);
  j = min(j, S);
  int e = i + j - S;
  if (e <= 0) return ivec2(i, j);
  if (i + 1 >= j + e) return ivec2(i - e, j);
  if (j >= i + e) return ivec2(i, j - e);
  return ivec2(S >> 1, S - (S >> 1));
}
// The texel of lattice texel ij in a patch (x, y, page, turned).
ivec2 patchTexel(vec4 sq, ivec2 ij) {
  ivec2 o = ivec2(sq.xy);
  return sq.w > 0.5 ? o + ivec2(u_s - 1 - ij.x, u_s - ij.y) : o + ij;
}
// Where view-map cell (u, v) lies in a strip, given row v's table entry
// (lo, the strip column and row of cell (lo, v)): clamped onto the row's
// stored cells, then along the strip, wrapping at most once (a row has at
// most R cells), so no fragment divides.
ivec2 stripPlace(int u, vec4 row) {
  int lo = int(row.x);
  int x = int(row.y) + clamp(u, lo, u_viewRes - 1 - lo) - lo;
  return x < u_viewRes ? ivec2(x, int(row.z)) : ivec2(x - u_viewRes, int(row.z) + 1);
}
vec3 slotSum(int j, int e, vec4 sq, vec2 uv, vec3 cell, ivec2 t0, ivec2 t1, ivec2 t2, ivec2 t3, vec4 sw) {
  if (e < 0) return vec3(0.0);
  ivec2 s0 = patchTexel(sq, t0);
  ivec2 s1 = patchTexel(sq, t1);
  ivec2 s2 = patchTexel(sq, t2);
  ivec2 s3 = patchTexel(sq, t3);
  float R = float(u_viewRes);
  float vx = clamp(uv.x * R - 0.5, 0.0, R - 1.0);
  float vy = clamp(uv.y * R - 0.5, 0.0, R - 1.0);
  int u0 = int(floor(vx));
  int v0 = int(floor(vy));
  int u1 = min(u0 + 1, u_viewRes - 1);
  int v1 = min(v0 + 1, u_viewRes - 1);
  float al = vx - float(u0);
  float be = vy - float(v0);
  vec4 vw = vec4((1.0 - al) * (1.0 - be), al * (1.0 - be), (1.0 - al) * be, al * be);
  vec4 row0 = texelFetch(u_viewCells, ivec2(v0, 0), 0);
  vec4 row1 = texelFetch(u_viewCells, ivec2(v1, 0), 0);
  ivec2 p0 = stripPlace(u0, row0);
  ivec2 p1 = stripPlace(u1, row0);
  ivec2 p2 = stripPlace(u0, row1);
  ivec2 p3 = stripPlace(u1, row1);
  ivec2 c0 = ivec2(cell.xy);
  int sBase = int(sq.z) * u_slots;
  int cBase = int(sq.z) * u_chromaSlots;
  int vBase = int(cell.z) * u_slots;
  int ri = 3 * v_elem.w + j;
  vec3 sum = vec3(0.0);
  for (int t = 0; t < u_terms; t++) {
    vec2 sa = record(u_surfRecY, u_surfRows, t, ri).xy;
    vec2 vy = record(u_viewRecY, u_viewRows, t, e).xy;
    int ls = sBase + t;
    int lv = vBase + t;
    float sy = dot(sw, vec4(texelFetch(u_surfY, ivec3(s0, ls), 0).r, texelFetch(u_surfY, ivec3(s1, ls), 0).r,
                            texelFetch(u_surfY, ivec3(s2, ls), 0).r, texelFetch(u_surfY, ivec3(s3, ls), 0).r));
    float vly = dot(vw, vec4(texelFetch(u_viewY, ivec3(c0 + p0, lv), 0).r, texelFetch(u_viewY, ivec3(c0 + p1, lv), 0).r,
                             texelFetch(u_viewY, ivec3(c0 + p2, lv), 0).r, texelFetch(u_viewY, ivec3(c0 + p3, lv), 0).r));
    vec3 S = vec3(sa.x * sy + sa.y, 0.0, 0.0);
    vec3 V = vec3(vy.x * vly + vy.y, 0.0, 0.0);
    // A term without chroma (half of them, by the paper's rule) costs no chroma fetches.
    int cs = int(texelFetch(u_termChroma, ivec2(t % ${RECORD_ROW}, t / ${RECORD_ROW}), 0).x);
    vec4 va = cs >= 0 ? record(u_viewRecC, u_viewChromaRows, cs, 2 * e) : vec4(-1.0);
    if (cs >= 0) {
      vec4 sb = record(u_surfRecC, u_surfRows, cs, ri);
      int lc = cBase + cs;
      vec2 c = sw.x * texelFetch(u_surfC, ivec3(s0, lc), 0).rg + sw.y * texelFetch(u_surfC, ivec3(s1, lc), 0).rg
             + sw.z * texelFetch(u_surfC, ivec3(s2, lc), 0).rg + sw.w * texelFetch(u_surfC, ivec3(s3, lc), 0).rg;
      S.yz = vec2(sb.x * c.x + sb.y, sb.z * c.y + sb.w);
    }
    if (va.x >= 0.0) {
      float cbBias = record(u_viewRecC, u_viewChromaRows, cs, 2 * e + 1).x;
      int q = int(va.x);
      int perPage = u_chromaCols * u_chromaRows;
      int r = q % perPage;
      int pg = q / perPage;
      ivec2 at = ivec2((r % u_chromaCols) * u_viewRes, (r / u_chromaCols) * u_strip);
      vec2 c = vw.x * texelFetch(u_viewC, ivec3(at + p0, pg), 0).rg + vw.y * texelFetch(u_viewC, ivec3(at + p1, pg), 0).rg
             + vw.z * texelFetch(u_viewC, ivec3(at + p2, pg), 0).rg + vw.w * texelFetch(u_viewC, ivec3(at + p3, pg), 0).rg;
      V.yz = vec2(va.y * c.x + va.z, va.w * c.y + cbBias);
    }
    sum += S * V;
  }
  return sum;
}
void main() {
  vec3 rgb;
  if (u_terms == 0) {
    // Before term 1: the coarse level where the archive has one.
    if (u_coarse == 0) discard;
    rgb = v_coarse;
  } else {
    // The spec's four surface taps, the same lattice texels in every slot.
    float sf = float(u_s);
    float x = clamp(v_b.x * sf - 0.5, 0.0, sf - 1.0);
    float y = clamp(v_b.y * sf - 0.5, 0.0, sf - 1.0);
    int i0 = int(floor(x));
    int j0 = int(floor(y));
    float f = x - float(i0);
    float g = y - float(j0);
    vec4 sw = vec4((1.0 - f) * (1.0 - g), f * (1.0 - g), (1.0 - f) * g, f * g);
    ivec2 t0 = stepBack(i0, j0);
    ivec2 t1 = stepBack(i0 + 1, j0);
    ivec2 t2 = stepBack(i0, j0 + 1);
    ivec2 t3 = stepBack(i0 + 1, j0 + 1);
    vec3 sum = slotSum(0, v_elem.x, v_sq0, v_view0, v_cell0, t0, t1, t2, t3, sw)
             + slotSum(1, v_elem.y, v_sq1, v_view1, v_cell1, t0, t1, t2, t3, sw)
             + slotSum(2, v_elem.z, v_sq2, v_view2, v_cell2, t0, t1, t2, t3, sw);
    rgb = sum;
    if (u_colour == 0) {
      float r = sum.x + 1.402 * sum.y;
      float b = sum.x + 1.772 * sum.z;
      rgb = vec3(r, (sum.x - 0.299 * r - 0.114 * b) / 0.587, b);
    }
  }
  rgb = clamp(rgb, 0.0, 1.0);
  outColour = vec4(srgb(rgb.r), srgb(rgb.g), srgb(rgb.b), 1.0);
}`;

function compile(gl, type, src) {
  const sh = gl.createShader(type);
  gl.shaderSource(sh, src);
  gl.compileShader(sh);
  if (!gl.getShaderParameter(sh, gl.COMPILE_STATUS)) throw new Error(`shader: ${gl.getShaderInfoLog(sh)}`);
  return sh;
}

/** World to clip for a pinhole camera (+x right, +y down, +z forward), depth [near, far] → [0, 1]. */
export function clipFromWorld(cam, near, far) {
  const { width: w, height: h, fx, fy, cx, cy } = cam;
  const a = far / (far - near);
  const b = (-far * near) / (far - near);
  // Column-major 4 × 4: proj · view, view = [R | t].
  const P = [2 * fx / w, 0, 0, 0, 0, -2 * fy / h, 0, 0, 2 * cx / w - 1, 1 - 2 * cy / h, a, 1, 0, 0, b, 0];
  const R = cam.rotation; // rows
  const t = cam.translation;
  const V = [R[0], R[3], R[6], 0, R[1], R[4], R[7], 0, R[2], R[5], R[8], 0, t[0], t[1], t[2], 1];
  const out = new Float32Array(16);
  for (let c = 0; c < 4; c++) {
    for (let r = 0; r < 4; r++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += P[k * 4 + r] * V[c * 4 + k];
      out[c * 4 + r] = s;
    }
  }
  return out;
}

/** The camera's centre: −Rᵀ t. */
export function eyeOf(cam) {
  const R = cam.rotation;
  const t = cam.translation;
  return [0, 1, 2].map((c) => -(R[c] * t[0] + R[3 + c] * t[1] + R[6 + c] * t[2]));
}

// Internal format → [format, type, bytes per texel].
const FORMATS = {
  R8: ['RED', 'UNSIGNED_BYTE', 1],
  RG8: ['RG', 'UNSIGNED_BYTE', 2],
};

export class Renderer {
  constructor(canvas) {
    const gl = canvas.getContext('webgl2', { antialias: false, alpha: false, depth: true, preserveDrawingBuffer: true, premultipliedAlpha: false });
    if (!gl) throw new Error('this browser has no WebGL2');
    this.gl = gl;
    this.canvas = canvas;
    const prog = gl.createProgram();
    gl.attachShader(prog, compile(gl, gl.VERTEX_SHADER, VS));
    gl.attachShader(prog, compile(gl, gl.FRAGMENT_SHADER, FS));
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(`program: ${gl.getProgramInfoLog(prog)}`);
    this.prog = prog;
    this.u = {};
    for (const n of ['u_clip', 'u_eye', 'u_elements', 'u_surfY', 'u_surfC', 'u_viewY', 'u_viewC', 'u_surfRecY', 'u_viewRecY', 'u_surfRecC', 'u_viewRecC', 'u_termChroma', 'u_viewCells', 'u_s', 'u_viewRes', 'u_strip', 'u_slots', 'u_chromaSlots', 'u_chromaCols', 'u_chromaRows', 'u_surfRows', 'u_viewRows', 'u_viewChromaRows', 'u_terms', 'u_coarse', 'u_colour']) {
      this.u[n] = gl.getUniformLocation(prog, n);
    }
    this.limits = {
      maxTextureSize: gl.getParameter(gl.MAX_TEXTURE_SIZE),
      maxLayers: gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS),
    };
    this.model = null;
    this.bytes = 0;
    this.termBytes = []; // the GPU bytes each term's maps occupy
    this.background = [0.08, 0.08, 0.1];
    this.readFb = gl.createFramebuffer();
    // Bound where a texture is not there yet (chroma before a term has any).
    this.empty = this.texture2dArray('RG8', 1, 1, 1);
    this.emptyFloat = this.floatTexture(1, 1, null);
    this.bytes = 0;
  }

  /** An R8 or RG8 2D array, zero-filled (WebGL initialises storage), read with texelFetch. */
  texture2dArray(fmt, w, h, layers) {
    const gl = this.gl;
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    const [W, H, L] = [Math.max(w, 1), Math.max(h, 1), Math.max(layers, 1)];
    gl.texStorage3D(gl.TEXTURE_2D_ARRAY, 1, gl[fmt], W, H, L);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    const bytes = W * H * L * FORMATS[fmt][2];
    this.bytes += bytes;
    return { tex, fmt, w: W, h: H, layers: L, bytes };
  }

  free(t) {
    if (!t) return;
    this.gl.deleteTexture(t.tex);
    this.bytes -= t.bytes;
  }

  /** A float 2D texture (RGBA32F, RG32F or R32F), nearest, for texelFetch. */
  floatTexture(w, h, data, fmt = 'RGBA32F') {
    const gl = this.gl;
    const [format, n] = { RGBA32F: ['RGBA', 4], RG32F: ['RG', 2], R32F: ['RED', 1] }[fmt];
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, tex);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl[fmt], w, h);
    if (data) gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, w, h, gl[format], gl.FLOAT, data);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    this.bytes += w * h * 4 * n;
    return { tex, format, bytes: w * h * 4 * n };
  }

  dropFloat(t) {
    if (!t) return;
    this.gl.deleteTexture(t.tex);
    this.bytes -= t.bytes;
  }

  /** Drops the model's GPU objects (a restart from the head). */
  clear() {
    const gl = this.gl;
    if (this.model) {
      const m = this.model;
      for (const g of m.groups) {
        gl.deleteVertexArray(g.vao);
        gl.deleteBuffer(g.floats);
        gl.deleteBuffer(g.ints);
        gl.deleteBuffer(g.coarse);
        this.free(g.surfY);
        this.free(g.surfC);
      }
      this.free(m.viewY);
      this.free(m.viewC);
      for (const t of [m.elements, m.surfRecY, m.viewRecY, m.surfRecC, m.viewRecC, m.termChroma, m.viewCells]) this.dropFloat(t);
    }
    this.model = null;
    this.bytes = 0;
    this.termBytes = [];
  }

  /** The geometry's layout (model.js): buffers, the luma textures and the records. */
  setGeometry(layout) {
    const gl = this.gl;
    this.clear();
    // chromaRecords: each chroma slot's records, kept to fill the chroma
    // record textures again when they grow (float textures cannot be
    // copied on the GPU without a float-renderable extension).
    const m = { layout, groups: [], slotsReady: 0, hasCoarse: false, chromaSlots: 0, chromaCells: 0, chromaRecords: [], surfRecC: null, viewRecC: null };
    // Element records: three RGBA32F texels each, rows of 1024.
    const texels = Math.max(layout.elements * 3, 1);
    const rows = Math.ceil(texels / 1024);
    const data = new Float32Array(1024 * rows * 4);
    data.set(layout.elementData.subarray(0, layout.elements * 12));
    m.elements = this.floatTexture(1024, rows, data);
    const rec = layout.records;
    m.surfRecY = this.floatTexture(RECORD_ROW, rec.surfaceRows * layout.slots, null, 'RG32F');
    m.viewRecY = this.floatTexture(RECORD_ROW, rec.viewRows * layout.slots, null, 'RG32F');
    const termRows = Math.ceil(Math.max(layout.slots, 1) / RECORD_ROW);
    m.termChroma = this.floatTexture(RECORD_ROW, termRows, new Float32Array(RECORD_ROW * termRows).fill(-1), 'R32F');
    const V = layout.view;
    m.viewCells = this.floatTexture(layout.viewRes, 1, V.rows);
    m.viewY = this.texture2dArray('R8', V.width, V.height, V.pages * layout.slots);
    m.viewC = null;
    for (const g of layout.groups) {
      const vao = gl.createVertexArray();
      gl.bindVertexArray(vao);
      const floats = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, floats);
      gl.bufferData(gl.ARRAY_BUFFER, g.floats, gl.STATIC_DRAW);
      const stride = FLOATS * 4;
      gl.enableVertexAttribArray(0);
      gl.vertexAttribPointer(0, 3, gl.FLOAT, false, stride, 0);
      gl.enableVertexAttribArray(1);
      gl.vertexAttribPointer(1, 1, gl.FLOAT, false, stride, 12);
      for (let k = 0; k < 3; k++) {
        gl.enableVertexAttribArray(2 + k);
        gl.vertexAttribPointer(2 + k, 4, gl.FLOAT, false, stride, 16 + 16 * k);
      }
      const ints = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, ints);
      gl.bufferData(gl.ARRAY_BUFFER, g.ints, gl.STATIC_DRAW);
      gl.enableVertexAttribArray(5);
      gl.vertexAttribIPointer(5, 4, gl.INT, INTS * 4, 0);
      const coarse = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, coarse);
      gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(g.triangles * 9), gl.STATIC_DRAW);
      gl.enableVertexAttribArray(6);
      gl.vertexAttribPointer(6, 3, gl.FLOAT, false, 12, 0);
      gl.bindVertexArray(null);
      this.bytes += g.floats.byteLength + g.ints.byteLength + g.triangles * 36;
      const surfY = g.pages ? this.texture2dArray('R8', g.width, g.height, g.pages * layout.slots) : null;
      m.groups.push({ ...g, vao, floats, ints, coarse, surfY, surfC: null, count: g.triangles * 3 });
    }
    this.model = m;
  }

  setCoarse(groups) {
    const gl = this.gl;
    groups.forEach((data, i) => {
      gl.bindBuffer(gl.ARRAY_BUFFER, this.model.groups[i].coarse);
      gl.bufferSubData(gl.ARRAY_BUFFER, 0, data);
    });
    this.model.hasCoarse = true;
  }

  /** Room for `slots` chroma slots per group page; existing layers kept. */
  ensureChromaSlots(slots) {
    const m = this.model;
    if (slots <= m.chromaSlots) return;
    // Half the terms at first (the paper's chroma rule), then doubling.
    const want = Math.min(m.layout.slots, Math.max(slots, Math.ceil(m.layout.slots / 2), 2 * m.chromaSlots));
    for (const g of m.groups) {
      if (!g.pages) continue;
      if (!g.surfC) {
        g.surfC = this.texture2dArray('RG8', g.width, g.height, g.pages * want);
        continue;
      }
      // Layer = page · slots + slot: with more slots per page every layer moves, so copy one by one.
      const next = this.texture2dArray('RG8', g.width, g.height, g.pages * want);
      this.copyLayers(g.surfC, next, (l) => Math.floor(l / m.chromaSlots) * want + (l % m.chromaSlots));
      this.free(g.surfC);
      g.surfC = next;
    }
    // The chroma records: one block per chroma slot, filled again from the kept ones.
    const rec = m.layout.records;
    this.dropFloat(m.surfRecC);
    this.dropFloat(m.viewRecC);
    m.surfRecC = this.floatTexture(RECORD_ROW, rec.surfaceRows * want, null);
    m.viewRecC = this.floatTexture(RECORD_ROW, rec.viewChromaRows * want, null);
    const gl = this.gl;
    m.chromaRecords.forEach((r, c) => {
      if (!r) return;
      gl.bindTexture(gl.TEXTURE_2D, m.surfRecC.tex);
      gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, c * rec.surfaceRows, RECORD_ROW, rec.surfaceRows, gl.RGBA, gl.FLOAT, r.surface);
      gl.bindTexture(gl.TEXTURE_2D, m.viewRecC.tex);
      gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, c * rec.viewChromaRows, RECORD_ROW, rec.viewChromaRows, gl.RGBA, gl.FLOAT, r.view);
    });
    m.chromaSlots = want;
  }

  copyLayers(from, to, where) {
    const gl = this.gl;
    gl.bindFramebuffer(gl.READ_FRAMEBUFFER, this.readFb);
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, to.tex);
    for (let l = 0; l < from.layers; l++) {
      gl.framebufferTextureLayer(gl.READ_FRAMEBUFFER, gl.COLOR_ATTACHMENT0, from.tex, 0, l);
      gl.copyTexSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, where(l), 0, 0, from.w, from.h);
    }
    gl.framebufferTextureLayer(gl.READ_FRAMEBUFFER, gl.COLOR_ATTACHMENT0, null, 0, 0);
    gl.bindFramebuffer(gl.READ_FRAMEBUFFER, null);
  }

  /** Room for `cells` chroma view cells. */
  ensureChromaCells(cells) {
    const m = this.model;
    if (cells <= m.chromaCells) return;
    const R = m.layout.viewRes;
    const H = m.layout.view.strip;
    const CV = m.layout.chromaView;
    const perPage = CV.cols * CV.rows;
    const pages = Math.ceil(cells / perPage);
    // One page grows by rows (doubling); more than one are whole pages.
    const haveRows = m.viewC ? m.viewC.h / H : 0;
    const rows = pages > 1 ? CV.rows : Math.min(CV.rows, Math.max(Math.ceil(cells / CV.cols), 2 * haveRows));
    const next = this.texture2dArray('RG8', CV.cols * R, rows * H, pages);
    if (m.viewC) {
      this.copyLayers(m.viewC, next, (l) => l);
      this.free(m.viewC);
    }
    m.viewC = next;
    m.chromaCells = pages > 1 ? pages * perPage : rows * CV.cols;
  }

  /** A completed term's uploads (model.js TermAssembler). */
  upload(term, uploads, info = {}) {
    const gl = this.gl;
    const m = this.model;
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    const before = this.bytes;
    if (info.chromaSlots) this.ensureChromaSlots(info.chromaSlots);
    if (info.chromaCells) this.ensureChromaCells(info.chromaCells);
    const put = (t, x, y, layer, w, h, data) => {
      const [format, type] = FORMATS[t.fmt];
      gl.bindTexture(gl.TEXTURE_2D_ARRAY, t.tex);
      gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, x, y, layer, w, h, 1, gl[format], gl[type], data);
    };
    const H = m.layout.view.strip;
    for (const u of uploads) {
      if (u.target === 'viewY') put(m.viewY, 0, 0, u.layer, m.viewY.w, m.viewY.h, u.data);
      else if (u.target === 'viewC') put(m.viewC, 0, u.row * H, u.page, m.viewC.w, u.rows * H, u.data);
      else if (u.target === 'surfaceY') {
        const g = m.groups[u.group];
        put(g.surfY, 0, 0, u.layer, g.width, g.height, u.data);
      } else if (u.target === 'surfaceC') {
        const g = m.groups[u.group];
        put(g.surfC, 0, 0, u.page * m.chromaSlots + u.chromaSlot, g.width, g.height, u.data);
      } else if (u.target === 'records') {
        const rec = m.layout.records;
        const sub = (t, row, rows, data) => {
          gl.bindTexture(gl.TEXTURE_2D, t.tex);
          gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, row, RECORD_ROW, rows, gl[t.format], gl.FLOAT, data);
        };
        sub(m.surfRecY, u.slot * rec.surfaceRows, rec.surfaceRows, u.surfaceY);
        sub(m.viewRecY, u.slot * rec.viewRows, rec.viewRows, u.viewY);
        if (u.chromaSlot >= 0) {
          m.chromaRecords[u.chromaSlot] = { surface: u.surfaceC, view: u.viewC };
          sub(m.surfRecC, u.chromaSlot * rec.surfaceRows, rec.surfaceRows, u.surfaceC);
          sub(m.viewRecC, u.chromaSlot * rec.viewChromaRows, rec.viewChromaRows, u.viewC);
        }
        gl.bindTexture(gl.TEXTURE_2D, m.termChroma.tex);
        gl.texSubImage2D(gl.TEXTURE_2D, 0, u.slot % RECORD_ROW, Math.floor(u.slot / RECORD_ROW), 1, 1, gl.RED, gl.FLOAT, new Float32Array([u.chromaSlot]));
      }
    }
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 4);
    // What this term's maps hold (its luma layers were allocated with the geometry).
    this.termBytes[term - 1] = info.bytes ?? this.bytes - before;
    m.slotsReady = Math.min(term, m.layout.slots);
  }

  /** Draws `terms` term slots (0: the coarse level or nothing) from `camera`. */
  draw(camera, terms) {
    const gl = this.gl;
    const { width, height } = this.canvas;
    gl.viewport(0, 0, width, height);
    gl.clearColor(this.background[0], this.background[1], this.background[2], 1);
    gl.clearDepth(1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    const m = this.model;
    if (!m) return;
    const K = Math.min(terms, m.slotsReady);
    if (K === 0 && !m.hasCoarse) return;
    const { centre, radius } = m.layout.bounds;
    const eye = eyeOf(camera);
    const dist = Math.hypot(eye[0] - centre[0], eye[1] - centre[1], eye[2] - centre[2]);
    const far = (dist + radius) * 1.01 + 1e-6;
    const near = Math.max((dist - radius) * 0.99, far * 1e-5);
    gl.enable(gl.DEPTH_TEST);
    gl.depthFunc(gl.LESS);
    gl.disable(gl.CULL_FACE);
    gl.disable(gl.BLEND);
    gl.useProgram(this.prog);
    gl.uniformMatrix4fv(this.u.u_clip, false, clipFromWorld(camera, near, far));
    gl.uniform3fv(this.u.u_eye, eye);
    const L = m.layout;
    const R = L.viewRes;
    [['u_elements', 0], ['u_surfY', 1], ['u_surfC', 2], ['u_viewY', 3], ['u_viewC', 4], ['u_surfRecY', 5], ['u_viewRecY', 6], ['u_viewCells', 7], ['u_surfRecC', 8], ['u_viewRecC', 9], ['u_termChroma', 10]].forEach(([n, unit]) => gl.uniform1i(this.u[n], unit));
    gl.uniform1i(this.u.u_viewRes, R);
    gl.uniform1i(this.u.u_strip, L.view.strip);
    gl.uniform1i(this.u.u_slots, L.slots);
    gl.uniform1i(this.u.u_chromaSlots, Math.max(m.chromaSlots, 1));
    gl.uniform1i(this.u.u_chromaCols, L.chromaView.cols);
    gl.uniform1i(this.u.u_chromaRows, L.chromaView.rows);
    gl.uniform1i(this.u.u_surfRows, L.records.surfaceRows);
    gl.uniform1i(this.u.u_viewRows, L.records.viewRows);
    gl.uniform1i(this.u.u_terms, K);
    gl.uniform1i(this.u.u_coarse, m.hasCoarse ? 1 : 0);
    gl.uniform1i(this.u.u_colour, L.colour);
    gl.uniform1i(this.u.u_viewChromaRows, L.records.viewChromaRows);
    const bind = (unit, target, tex) => {
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(target, tex);
    };
    bind(0, gl.TEXTURE_2D, m.elements.tex);
    bind(3, gl.TEXTURE_2D_ARRAY, m.viewY.tex);
    bind(4, gl.TEXTURE_2D_ARRAY, (m.viewC || this.empty).tex);
    bind(5, gl.TEXTURE_2D, m.surfRecY.tex);
    bind(6, gl.TEXTURE_2D, m.viewRecY.tex);
    bind(7, gl.TEXTURE_2D, m.viewCells.tex);
    bind(8, gl.TEXTURE_2D, (m.surfRecC || this.emptyFloat).tex);
    bind(9, gl.TEXTURE_2D, (m.viewRecC || this.emptyFloat).tex);
    bind(10, gl.TEXTURE_2D, m.termChroma.tex);
    for (const g of m.groups) {
      if (!g.count) continue;
      bind(1, gl.TEXTURE_2D_ARRAY, (g.surfY || this.empty).tex);
      bind(2, gl.TEXTURE_2D_ARRAY, (g.surfC || this.empty).tex);
      gl.uniform1i(this.u.u_s, g.s);
      gl.bindVertexArray(g.vao);
      gl.drawArrays(gl.TRIANGLES, 0, g.count);
    }
    gl.bindVertexArray(null);
  }

  /** Gives the GPU objects and the context back (an element taken off the page). */
  destroy() {
    this.clear();
    this.gl.deleteProgram(this.prog);
    // Browsers hold a few WebGL contexts per page; drop this one now.
    this.gl.getExtension('WEBGL_lose_context')?.loseContext();
  }

  /** The canvas as RGBA rows, top row first (for tests and screenshots). */
  pixels() {
    const gl = this.gl;
    const { width, height } = this.canvas;
    const px = new Uint8Array(width * height * 4);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, px);
    const out = new Uint8Array(px.length);
    const row = width * 4;
    for (let y = 0; y < height; y++) out.set(px.subarray((height - 1 - y) * row, (height - y) * row), y * row);
    return out;
  }
}
