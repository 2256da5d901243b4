// WebGL2 renderer of the spec's *Rendering* rules (Eq. 8), the same rules as
// the CPU reference renderer and the native wgpu one (shaders/light_field.wgsl):
// bilinear surface taps inside the triangle's half of its square (the unused
// half holds the step-back texels, model.js), bilinear view taps clamped to
// the map's cells, the eye direction per vertex in each element's frame,
// interpolated perspective-correctly like the barycentrics.
//
// One draw per size group: the fragment shader sums the first K term slots
// of the pixel's triangle's elements and writes sRGB, with an ordinary depth
// test. (The native renderer accumulates one pass per term into a float
// target, the paper's texture-sorted loop; summing in the shader gives the
// same value per pixel and needs no float render target, which WebGL2 has
// only as an extension.) Textures are allocated once, at the geometry, and
// filled per term with texSubImage3D.

import { FLOATS } from './model.js';

const VS = `#version 300 es
precision highp float;
precision highp int;
uniform mat4 u_clip;
uniform vec3 u_eye;
uniform highp sampler2D u_elements;
layout(location = 0) in vec3 a_pos;
layout(location = 1) in float a_corner;
layout(location = 2) in vec3 a_sq0;
layout(location = 3) in vec3 a_sq1;
layout(location = 4) in vec3 a_sq2;
layout(location = 5) in ivec3 a_elem;
layout(location = 6) in vec3 a_coarse;
out vec2 v_b;
out vec2 v_view0;
out vec2 v_view1;
out vec2 v_view2;
out vec3 v_coarse;
flat out ivec3 v_elem;
flat out vec3 v_sq0;
flat out vec3 v_sq1;
flat out vec3 v_sq2;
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
uniform sampler2DArray u_surface;
uniform sampler2DArray u_view;
uniform float u_s;
uniform vec2 u_texel;
uniform vec2 u_viewTexel;
uniform float u_viewRes;
uniform int u_slots;
uniform int u_terms;
uniform int u_coarse;
uniform int u_colour;
in vec2 v_b;
in vec2 v_view0;
in vec2 v_view1;
in vec2 v_view2;
in vec3 v_coarse;
flat in ivec3 v_elem;
flat in vec3 v_sq0;
flat in vec3 v_sq1;
flat in vec3 v_sq2;
flat in vec3 v_cell0;
flat in vec3 v_cell1;
flat in vec3 v_cell2;
out vec4 outColour;

float srgb(float v) {
  return v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
}
vec3 slotSum(int e, vec3 sq, vec2 uv, vec3 cell, vec2 xy) {
  if (e < 0) return vec3(0.0);
  vec2 suv = (sq.xy + xy + 0.5) * u_texel;
  float vx = clamp(uv.x * u_viewRes - 0.5, 0.0, u_viewRes - 1.0);
  float vy = clamp(uv.y * u_viewRes - 0.5, 0.0, u_viewRes - 1.0);
  vec2 vuv = (cell.xy + vec2(vx, vy) + 0.5) * u_viewTexel;
  float sBase = sq.z * float(u_slots);
  float vBase = cell.z * float(u_slots);
  vec3 sum = vec3(0.0);
  for (int t = 0; t < u_terms; t++) {
    vec3 s = texture(u_surface, vec3(suv, sBase + float(t))).xyz;
    vec3 v = texture(u_view, vec3(vuv, vBase + float(t))).xyz;
    sum += s * v;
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
    float x = clamp(v_b.x * u_s - 0.5, 0.0, u_s - 1.0);
    float y = clamp(v_b.y * u_s - 0.5, 0.0, u_s - 1.0);
    vec2 xy = vec2(x, y);
    vec3 sum = slotSum(v_elem.x, v_sq0, v_view0, v_cell0, xy)
             + slotSum(v_elem.y, v_sq1, v_view1, v_cell1, xy)
             + slotSum(v_elem.z, v_sq2, v_view2, v_cell2, xy);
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
    for (const n of ['u_clip', 'u_eye', 'u_elements', 'u_surface', 'u_view', 'u_s', 'u_texel', 'u_viewTexel', 'u_viewRes', 'u_slots', 'u_terms', 'u_coarse', 'u_colour']) {
      this.u[n] = gl.getUniformLocation(prog, n);
    }
    this.limits = {
      maxTextureSize: gl.getParameter(gl.MAX_TEXTURE_SIZE),
      maxLayers: gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS),
    };
    this.model = null;
    this.bytes = 0;
    this.background = [0.08, 0.08, 0.1];
  }

  texture2dArray(w, h, layers) {
    const gl = this.gl;
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    gl.texStorage3D(gl.TEXTURE_2D_ARRAY, 1, gl.RGBA16F, Math.max(w, 1), Math.max(h, 1), Math.max(layers, 1));
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    this.bytes += Math.max(w, 1) * Math.max(h, 1) * Math.max(layers, 1) * 8;
    return tex;
  }

  /** Drops the model's GPU objects (a restart from the head). */
  clear() {
    const gl = this.gl;
    if (this.model) {
      for (const g of this.model.groups) {
        gl.deleteVertexArray(g.vao);
        gl.deleteBuffer(g.floats);
        gl.deleteBuffer(g.ints);
        gl.deleteBuffer(g.coarse);
        gl.deleteTexture(g.surface);
      }
      gl.deleteTexture(this.model.view);
      gl.deleteTexture(this.model.elements);
    }
    this.model = null;
    this.bytes = 0;
  }

  /** The geometry's layout (model.js): buffers and every texture, allocated once. */
  setGeometry(layout) {
    const gl = this.gl;
    this.clear();
    const m = { layout, groups: [], slotsReady: 0, hasCoarse: false };
    // Element records: three RGBA32F texels each, rows of 1024.
    const texels = Math.max(layout.elements * 3, 1);
    const rows = Math.ceil(texels / 1024);
    const data = new Float32Array(1024 * rows * 4);
    data.set(layout.elementData.subarray(0, layout.elements * 12));
    m.elements = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, m.elements);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, 1024, rows, 0, gl.RGBA, gl.FLOAT, data);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    this.bytes += data.byteLength;
    const V = layout.view;
    m.view = this.texture2dArray(V.width, V.height, V.pages * layout.slots);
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
        gl.vertexAttribPointer(2 + k, 3, gl.FLOAT, false, stride, 16 + 12 * k);
      }
      const ints = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, ints);
      gl.bufferData(gl.ARRAY_BUFFER, g.ints, gl.STATIC_DRAW);
      gl.enableVertexAttribArray(5);
      gl.vertexAttribIPointer(5, 3, gl.INT, 12, 0);
      const coarse = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, coarse);
      gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(g.triangles * 9), gl.STATIC_DRAW);
      gl.enableVertexAttribArray(6);
      gl.vertexAttribPointer(6, 3, gl.FLOAT, false, 12, 0);
      gl.bindVertexArray(null);
      this.bytes += g.floats.byteLength + g.ints.byteLength + g.triangles * 36;
      const surface = g.pages ? this.texture2dArray(g.width, g.height, g.pages * layout.slots) : null;
      m.groups.push({ ...g, vao, floats, ints, coarse, surface, count: g.triangles * 3 });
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

  /** A completed term's layer uploads. */
  upload(term, uploads) {
    const gl = this.gl;
    const m = this.model;
    for (const u of uploads) {
      if (u.target === 'view') {
        gl.bindTexture(gl.TEXTURE_2D_ARRAY, m.view);
        gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, u.layer, m.layout.view.width, m.layout.view.height, 1, gl.RGBA, gl.HALF_FLOAT, u.data);
      } else {
        const g = m.groups[u.group];
        gl.bindTexture(gl.TEXTURE_2D_ARRAY, g.surface);
        gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, u.layer, g.width, g.height, 1, gl.RGBA, gl.HALF_FLOAT, u.data);
      }
    }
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
    gl.uniform1i(this.u.u_elements, 0);
    gl.uniform1i(this.u.u_surface, 1);
    gl.uniform1i(this.u.u_view, 2);
    gl.uniform1f(this.u.u_viewRes, m.layout.viewRes);
    gl.uniform2f(this.u.u_viewTexel, 1 / m.layout.view.width, 1 / m.layout.view.height);
    gl.uniform1i(this.u.u_slots, m.layout.slots);
    gl.uniform1i(this.u.u_terms, K);
    gl.uniform1i(this.u.u_coarse, m.hasCoarse ? 1 : 0);
    gl.uniform1i(this.u.u_colour, m.layout.colour);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, m.elements);
    gl.activeTexture(gl.TEXTURE2);
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, m.view);
    for (const g of m.groups) {
      if (!g.count) continue;
      gl.activeTexture(gl.TEXTURE1);
      gl.bindTexture(gl.TEXTURE_2D_ARRAY, g.surface);
      gl.uniform1f(this.u.u_s, g.s);
      gl.uniform2f(this.u.u_texel, 1 / g.width, 1 / g.height);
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
