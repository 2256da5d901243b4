// The decoded archive in the layout the WebGL2 renderer draws from, built
// once at the geometry and filled term by term. Data only (typed arrays), so
// it runs in the worker and under `node --test`.
//
// Textures (the renderer allocates each once, at full size):
// - per size group, a 2D array of RGBA16F surface texels, W × H (the spec's
//   atlas page) with `pages × slots` layers: layer = page · slots + slot;
// - one 2D array of RGBA16F view texels, the view maps expanded to R × R and
//   tiled in cells (our own tiling, below), layer = page · slots + slot.
// Slot n of an element and channel holds its n-th term in that channel (the
// spec's *Assembling the model*), so a K-term draw reads slots 0 … K−1.
// Values are dequantised here (bias + scale · q / 255) so that the hardware's
// bilinear filter over them is the spec's tap rule: each surface square's
// unused half repeats the texel the spec's hypotenuse step-back reads.

import { FormatError, texelIndex } from './decoder.js';

const NONE = 0xffffffff;
// Floats per drawn vertex: position 3, corner 1, the three slots' squares (x, y, page).
export const FLOATS = 13;
// View atlas pages: 2048 is every WebGL2's guaranteed texture size.
export const VIEW_PAGE = 2048;

// Float32 to IEEE half, round to nearest even (for RGBA16F uploads).
const f32 = new Float32Array(1);
const u32 = new Uint32Array(f32.buffer);
export function toHalf(v) {
  f32[0] = v;
  const x = u32[0];
  const sign = (x >>> 16) & 0x8000;
  const exp = (x >>> 23) & 0xff;
  let mant = x & 0x7fffff;
  if (exp === 0xff) return sign | 0x7c00 | (mant ? 0x200 : 0);
  let e = exp - 127 + 15;
  if (e >= 31) return sign | 0x7c00;
  if (e <= 0) {
    if (e < -10) return sign;
    mant |= 0x800000;
    const shift = 14 - e;
    let h = mant >>> shift;
    const rem = mant & ((1 << shift) - 1);
    const half = 1 << (shift - 1);
    if (rem > half || (rem === half && h & 1)) h++;
    return sign | h;
  }
  let h = (e << 10) | (mant >>> 13);
  const rem = mant & 0x1fff;
  if (rem > 0x1000 || (rem === 0x1000 && h & 1)) h++;
  return sign | h;
}

export function fromHalf(h) {
  const s = h & 0x8000 ? -1 : 1;
  const e = (h >>> 10) & 0x1f;
  const m = h & 0x3ff;
  if (e === 0) return s * m * 2 ** -24;
  if (e === 31) return m ? NaN : s * Infinity;
  return s * (1 + m / 1024) * 2 ** (e - 15);
}

const srgbToLinear = (v) => (v <= 0.04045 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4);

/**
 * The GPU-facing layout of a geometry: vertex data per group, element
 * records, texture sizes. `slots` is the term slots to allocate (≤ T).
 */
export function layoutModel(geometry, manifest, slots) {
  const { groups, elements, triangles, triElements, positions, place } = geometry;
  const R = geometry.viewRes;
  const cols = Math.max(1, Math.floor(VIEW_PAGE / R));
  const rows = Math.max(1, Math.floor(VIEW_PAGE / R));
  const E = elements.length;
  const viewCols = Math.min(cols, Math.max(E, 1));
  const viewRows = Math.min(rows, Math.max(Math.ceil(E / viewCols), 1));
  const view = {
    cols: viewCols,
    width: viewCols * R,
    height: viewRows * R,
    pages: Math.max(1, Math.ceil(E / (viewCols * viewRows))),
  };
  // Per element: frame x, y and its view cell (x, y, page), one RGBA32F texel each.
  const elementData = new Float32Array(Math.max(E, 1) * 12);
  for (let e = 0; e < E; e++) {
    const el = elements[e];
    const q = e % (viewCols * viewRows);
    elementData.set([el.x[0], el.x[1], el.x[2], 0, el.y[0], el.y[1], el.y[2], 0,
      (q % viewCols) * R, Math.floor(q / viewCols) * R, Math.floor(e / (viewCols * viewRows)), 0], 12 * e);
  }
  const out = [];
  for (const grp of groups) {
    const n = grp.triangles.length;
    // Per vertex: position 3, corner 1, slot squares 3 × (x, y, page).
    const floats = new Float32Array(n * 3 * FLOATS);
    const ints = new Int32Array(n * 3 * 3);
    grp.triangles.forEach((t, rank) => {
      const e = [triElements[3 * t], triElements[3 * t + 1], triElements[3 * t + 2]];
      // A slot repeating an earlier slot's element adds nothing (spec *Rendering*, 2).
      const used = e.map((x, k) => (x === NONE || e.slice(0, k).includes(x) ? -1 : x));
      for (let c = 0; c < 3; c++) {
        const vtx = triangles[3 * t + c];
        const o = (rank * 3 + c) * FLOATS;
        floats[o] = positions[3 * vtx];
        floats[o + 1] = positions[3 * vtx + 1];
        floats[o + 2] = positions[3 * vtx + 2];
        floats[o + 3] = c;
        for (let k = 0; k < 3; k++) {
          floats[o + 4 + 3 * k] = place[4 * t + 1] + k * grp.s;
          floats[o + 5 + 3 * k] = place[4 * t + 2];
          floats[o + 6 + 3 * k] = place[4 * t];
        }
        ints.set(used, (rank * 3 + c) * 3);
      }
    });
    out.push({ s: grp.s, width: grp.atlas.width, height: grp.atlas.height, pages: grp.atlas.pages, triangles: n, floats, ints });
  }
  return {
    colour: manifest.colour_space === 'linear-rgb' ? 1 : 0,
    viewRes: R,
    terms: geometry.declaredTerms,
    slots,
    bounds: geometry.bounds,
    elements: E,
    elementData,
    view,
    groups: out,
  };
}

/** The coarse level as a vertex stream per group: linear RGB per drawn vertex. */
export function coarseVertices(geometry, coarse) {
  const lin = Array.from({ length: 256 }, (_, q) => srgbToLinear(q / 255));
  return geometry.groups.map((grp) => {
    const out = new Float32Array(grp.triangles.length * 9);
    grp.triangles.forEach((t, rank) => {
      for (let c = 0; c < 3; c++) {
        const v = geometry.triangles[3 * t + c];
        for (let a = 0; a < 3; a++) out[(rank * 3 + c) * 3 + a] = lin[coarse[3 * v + a]];
      }
    });
    return out;
  });
}

/**
 * Term assembly: the chunks of one term are held until all G have parsed
 * (an element's presence sits in its view group's chunk, which may follow
 * its triangles' chunks), then written into term k's slot (k − 1); returns
 * the layer uploads that term made.
 */
export class TermAssembler {
  constructor(geometry, layout) {
    this.g = geometry;
    this.layout = layout;
    this.held = new Map();
    this.surface = layout.groups.map(() => []); // per group, per slot: Uint16Array
    this.views = []; // per slot
    // Per class s: for each square position, the texel index the spec reads there.
    this.squares = new Map();
  }
  square(s) {
    let m = this.squares.get(s);
    if (m) return m;
    m = new Int32Array(s * s);
    for (let j = 0; j < s; j++) {
      for (let i = 0; i < s; i++) {
        let a = i;
        let b = j;
        while (a + b > s - 1) {
          if (a >= b) a--;
          else b--;
        }
        m[j * s + i] = b * s + a; // square position of the texel read
      }
    }
    this.squares.set(s, m);
    return m;
  }
  slotArray(list, slot, len) {
    if (!list[slot]) list[slot] = new Uint16Array(len);
    return list[slot];
  }
  /** Adds a parsed term chunk; when the term is whole, returns its uploads. */
  add(chunk) {
    const k = chunk.term;
    let held = this.held.get(k);
    if (!held) this.held.set(k, (held = []));
    held[chunk.group] = chunk;
    if (held.filter(Boolean).length < this.g.groups.length) return null;
    this.held.delete(k);
    return this.complete(k, held);
  }
  complete(k, chunks) {
    const { g, layout } = this;
    const slots = layout.slots;
    // Term numbers are global (spec: *Assembling the model*): term k fills
    // slot k − 1 for every element that has it; one that skips a term has
    // zeros in that slot, as if its maps were zero.
    const slot = k - 1;
    const present = (e, c) => {
      const el = g.elements[e];
      const ch = chunks[el.viewGroup];
      return (ch.presence[el.viewRank] >> c) & 1;
    };
    const dirty = new Set();
    // Surface patches.
    chunks.forEach((ch, gi) => {
      const grp = g.groups[gi];
      const L = layout.groups[gi];
      const s = grp.s;
      const sq = this.square(s);
      const src2col = Int32Array.from(sq, (v) => v % s);
      const src2row = Int32Array.from(sq, (v) => Math.floor(v / s));
      const lut = new Uint16Array(256);
      const page = L.width * L.height;
      const plane = page * L.pages; // bytes per channel plane in the chunk
      grp.triangles.forEach((t, r) => {
        const p = g.place[4 * t];
        const x0 = g.place[4 * t + 1];
        const y0 = g.place[4 * t + 2];
        for (let j = 0; j < 3; j++) {
          const e = g.triElements[3 * t + j];
          if (e === NONE) continue;
          for (let c = 0; c < 3; c++) {
            if (!present(e, c)) continue;
            if (slot >= slots) continue;
            const a = 2 * ((r * 3 + j) * 3 + c);
            const scale = ch.surfaceAffine[a] / 255;
            const bias = ch.surfaceAffine[a + 1];
            const dst = this.slotArray(this.surface[gi], slot, 4 * plane);
            dirty.add(`s${gi}:${slot}`);
            const xs = x0 + j * s;
            // Big squares: dequantise the 256 byte values once, not every texel.
            if (s * s > 512) {
              for (let q = 0; q < 256; q++) lut[q] = toHalf(bias + scale * q);
            }
            const from = c * plane + p * page + y0 * L.width + xs;
            const to = p * page + y0 * L.width + xs;
            for (let yy = 0; yy < s; yy++) {
              for (let xx = 0; xx < s; xx++) {
                const src = sq[yy * s + xx];
                const q = ch.surface[from + src2row[src] * L.width + src2col[src]];
                dst[4 * (to + yy * L.width + xx) + c] = s * s > 512 ? lut[q] : toHalf(bias + scale * q);
              }
            }
          }
        }
      });
    });
    // View maps, expanded to R × R.
    const R = g.viewRes;
    const V = layout.view;
    const vpage = V.width * V.height;
    const disc = g.disc;
    chunks.forEach((ch, gi) => {
      g.groups[gi].elements.forEach((e, m) => {
        for (let c = 0; c < 3; c++) {
          if (!((ch.presence[m] >> c) & 1)) continue;
          if (slot >= slots) continue;
          const dst = this.slotArray(this.views, slot, 4 * vpage * V.pages);
          dirty.add(`v:${slot}`);
          const scale = ch.viewAffine[2 * (m * 3 + c)] / 255;
          const bias = ch.viewAffine[2 * (m * 3 + c) + 1];
          const base = (m * 3 + c) * ch.D;
          const cell = layout.elementData.subarray(12 * e + 8, 12 * e + 11);
          const pg = cell[2] * vpage;
          for (let v = 0; v < R; v++) {
            for (let u = 0; u < R; u++) {
              const idx = disc ? disc.start[v] + Math.min(Math.max(u, disc.lo[v]), disc.hi[v]) - disc.lo[v] : v * R + u;
              const q = ch.views[base + idx];
              dst[4 * (pg + (cell[1] + v) * V.width + cell[0] + u) + c] = toHalf(bias + scale * q);
            }
          }
        }
      });
    });
    const uploads = [];
    for (const key of dirty) {
      if (key.startsWith('v:')) {
        const slot = Number(key.slice(2));
        for (let p = 0; p < V.pages; p++) {
          uploads.push({ target: 'view', layer: p * slots + slot, data: this.views[slot].slice(4 * vpage * p, 4 * vpage * (p + 1)) });
        }
      } else {
        const [gi, slot] = key.slice(1).split(':').map(Number);
        const L = layout.groups[gi];
        const page = L.width * L.height;
        for (let p = 0; p < L.pages; p++) {
          uploads.push({ target: 'surface', group: gi, layer: p * slots + slot, data: this.surface[gi][slot].slice(4 * page * p, 4 * page * (p + 1)) });
        }
      }
    }
    return { term: k, uploads };
  }
  /** The load is over: drops the staging arrays. */
  release() {
    this.surface = this.layout.groups.map(() => []);
    this.views = [];
  }
}

/**
 * Every texture the renderer allocates for `layout` against the device's
 * limits: the element records (rows of 1024 texels, three per element), the
 * view atlas and each group's surface atlas (pages × slots layers). Throws a
 * FormatError naming each that does not fit, instead of a black render.
 */
export function checkLimits(layout, limits) {
  const textures = [
    { what: 'the element records', width: 1024, height: Math.ceil(Math.max(layout.elements * 3, 1) / 1024), layers: 1 },
    { what: 'the view atlas', width: layout.view.width, height: layout.view.height, layers: layout.view.pages * layout.slots },
    ...layout.groups
      .filter((g) => g.pages)
      .map((g, i) => ({ what: `size group ${i}'s atlas`, width: g.width, height: g.height, layers: g.pages * layout.slots })),
  ];
  const bad = [];
  for (const t of textures) {
    const size = Math.max(t.width, t.height);
    if (size > limits.maxTextureSize) bad.push(`${t.what} is ${t.width} × ${t.height} texels (the limit is ${limits.maxTextureSize})`);
    if (t.layers > limits.maxLayers) bad.push(`${t.what} needs ${t.layers} layers (the limit is ${limits.maxLayers})`);
  }
  if (bad.length) throw new FormatError(`this archive does not fit this browser's WebGL2: ${bad.join('; ')}`);
}
