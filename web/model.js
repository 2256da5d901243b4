// The decoded archive in the layout the WebGL2 renderer draws from, built
// once at the geometry and filled term by term. Data only (typed arrays), so
// it runs in the worker and under `node --test`.
//
// The maps stay at the precision they are stored at: 8-bit texels, with
// each map's scale and bias in a record texture the shader applies after
// the hardware's bilinear filter (the affine map commutes with it). Textures:
// - per size group, an R8 2D array of luma surface texels, W × H (the spec's
//   atlas page) with `pages × slots` layers (layer = page · slots + slot),
//   and an RG8 array of chroma texels with `pages × chroma slots` layers,
//   a chroma slot only for a term that carries chroma;
// - an R8 2D array of luma view texels, the view maps expanded to R × R and
//   tiled in cells (our own tiling, below), layer = page · slots + slot;
// - an RG8 2D array of chroma view cells, one per distinct (Cr, Cb) pair of
//   maps (a shared chroma codebook makes them few), cell = page, row, column;
// - RGBA32F records, term-major: per triangle and slot two texels (surface
//   scale and bias of Y, Cr, Cb; the term's chroma slot), per element two
//   (view scale and bias of Y, Cr, Cb; its chroma view cell).
// Slot n of an element and channel holds its n-th term in that channel (the
// spec's *Assembling the model*), so a K-term draw reads slots 0 … K−1. Each
// surface square's unused half repeats the texel the spec's hypotenuse
// step-back reads, so the hardware filter over the square is the spec's tap.

import { FormatError, texelIndex } from './decoder.js';

const NONE = 0xffffffff;
// Floats per drawn vertex: position 3, corner 1, the three slots' squares (x, y, page).
export const FLOATS = 13;
// Ints per drawn vertex: the three slots' elements and the triangle.
export const INTS = 4;
// Record textures are rows of this many RGBA32F texels.
export const RECORD_ROW = 1024;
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
    const ints = new Int32Array(n * 3 * INTS);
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
        ints.set(used, (rank * 3 + c) * INTS);
        ints[(rank * 3 + c) * INTS + 3] = t;
      }
    });
    out.push({ s: grp.s, width: grp.atlas.width, height: grp.atlas.height, pages: grp.atlas.pages, triangles: n, floats, ints });
  }
  const N = triangles.length / 3;
  return {
    colour: manifest.colour_space === 'linear-rgb' ? 1 : 0,
    viewRes: R,
    terms: geometry.declaredTerms,
    slots,
    bounds: geometry.bounds,
    triangles: N,
    elements: E,
    elementData,
    view,
    // Chroma view cells: the view atlas's columns, pages of `rows` rows.
    chromaView: { cols: Math.max(1, Math.floor(VIEW_PAGE / R)), rows: Math.max(1, Math.floor(VIEW_PAGE / R)) },
    // Rows of records per term: 2 texels per triangle slot, 2 per element.
    records: { surfaceRows: Math.max(1, Math.ceil((N * 3 * 2) / RECORD_ROW)), viewRows: Math.max(1, Math.ceil((E * 2) / RECORD_ROW)) },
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
 * the uploads that term makes and the GPU bytes its maps occupy.
 */
export class TermAssembler {
  constructor(geometry, layout) {
    this.g = geometry;
    this.layout = layout;
    this.held = new Map();
    // Per class s: for each square position, the texel index the spec reads there.
    this.squares = new Map();
    this.chromaSlots = 0; // chroma surface slots handed out, in term order
    this.chromaCells = new Map(); // (Cr, Cb) view bytes → cell
    this.chromaStage = []; // chroma view pages (RG8), kept to upload whole rows
    // The last term's arrays, for tests: per group Y and CrCb, views Y, records.
    this.last = null;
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
  /** The chroma view cell of a (Cr, Cb) pair of maps, and whether it is new. */
  chromaCell(cr, cb) {
    let key = '';
    for (let i = 0; i < cr.length; i += 0x4000) key += String.fromCharCode.apply(null, cr.subarray(i, i + 0x4000));
    key += '|';
    for (let i = 0; i < cb.length; i += 0x4000) key += String.fromCharCode.apply(null, cb.subarray(i, i + 0x4000));
    const had = this.chromaCells.get(key);
    if (had !== undefined) return [had, false];
    const cell = this.chromaCells.size;
    this.chromaCells.set(key, cell);
    return [cell, true];
  }
  complete(k, chunks) {
    const { g, layout } = this;
    const slots = layout.slots;
    // Term numbers are global (spec: *Assembling the model*): term k fills
    // slot k − 1 for every element that has it; one that skips a term has
    // zero scale and bias in that slot, as if its maps were zero.
    const slot = k - 1;
    if (slot >= slots) return { term: k, uploads: [], bytes: 0 };
    const present = (e, c) => {
      const el = g.elements[e];
      const ch = chunks[el.viewGroup];
      return (ch.presence[el.viewRank] >> c) & 1;
    };
    const hasChroma = chunks.some((ch) => ch.presence.some((p) => p & 6));
    const chromaSlot = hasChroma ? this.chromaSlots++ : -1;
    const uploads = [];
    let bytes = 0;
    const rec = layout.records;
    const surfRec = new Float32Array(rec.surfaceRows * RECORD_ROW * 4);
    const viewRec = new Float32Array(rec.viewRows * RECORD_ROW * 4);
    const last = { surfaceY: [], surfaceC: [], viewY: null, surfRec, viewRec, chromaSlot };
    // Surface patches: the chunk's bytes, each square's unused half filled.
    chunks.forEach((ch, gi) => {
      const grp = g.groups[gi];
      const L = layout.groups[gi];
      if (!L.pages) return;
      const s = grp.s;
      const sq = this.square(s);
      const src2col = Int32Array.from(sq, (v) => v % s);
      const src2row = Int32Array.from(sq, (v) => Math.floor(v / s));
      const page = L.width * L.height;
      const plane = page * L.pages; // bytes per channel plane in the chunk
      const Y = new Uint8Array(plane);
      const C = hasChroma ? new Uint8Array(2 * plane) : null;
      grp.triangles.forEach((t, r) => {
        const p = g.place[4 * t];
        const x0 = g.place[4 * t + 1];
        const y0 = g.place[4 * t + 2];
        for (let j = 0; j < 3; j++) {
          const e = g.triElements[3 * t + j];
          if (e === NONE) continue;
          const o = 4 * 2 * (t * 3 + j);
          for (let c = 0; c < 3; c++) {
            if (!present(e, c)) continue;
            const a = 2 * ((r * 3 + j) * 3 + c);
            // Scale per unit of the texture's 0–1 (the byte over 255), bias.
            surfRec[o + 2 * c] = ch.surfaceAffine[a];
            surfRec[o + 2 * c + 1] = ch.surfaceAffine[a + 1];
            const xs = x0 + j * s;
            const from = c * plane + p * page + y0 * L.width + xs;
            const to = p * page + y0 * L.width + xs;
            for (let yy = 0; yy < s; yy++) {
              for (let xx = 0; xx < s; xx++) {
                const src = sq[yy * s + xx];
                const q = ch.surface[from + src2row[src] * L.width + src2col[src]];
                const at = to + yy * L.width + xx;
                if (c === 0) Y[at] = q;
                else C[2 * at + c - 1] = q;
              }
            }
          }
          surfRec[o + 6] = chromaSlot;
        }
      });
      for (let p = 0; p < L.pages; p++) {
        uploads.push({ target: 'surfaceY', group: gi, layer: p * slots + slot, data: Y.slice(page * p, page * (p + 1)) });
        if (C) uploads.push({ target: 'surfaceC', group: gi, page: p, chromaSlot, data: C.slice(2 * page * p, 2 * page * (p + 1)) });
      }
      bytes += plane * (C ? 3 : 1);
      last.surfaceY[gi] = Y;
      last.surfaceC[gi] = C;
    });
    // View maps, expanded to R × R: luma in the element's cell of this
    // slot, chroma in the cell of its (Cr, Cb) pair.
    const R = g.viewRes;
    const V = layout.view;
    const CV = layout.chromaView;
    const vpage = V.width * V.height;
    const cpage = CV.cols * R * CV.rows * R;
    const disc = g.disc;
    const VY = new Uint8Array(vpage * V.pages);
    const expand = (src, dst, stride, off, width, x, y) => {
      for (let v = 0; v < R; v++) {
        for (let u = 0; u < R; u++) {
          const idx = disc ? disc.start[v] + Math.min(Math.max(u, disc.lo[v]), disc.hi[v]) - disc.lo[v] : v * R + u;
          dst[stride * ((y + v) * width + x + u) + off] = src[idx];
        }
      }
    };
    const before = this.chromaCells.size;
    chunks.forEach((ch, gi) => {
      g.groups[gi].elements.forEach((e, m) => {
        const o = 4 * 2 * e;
        const map = (c) => ch.views.subarray((m * 3 + c) * ch.D, (m * 3 + c + 1) * ch.D);
        viewRec[o + 2] = -1;
        if ((ch.presence[m] & 1) && present(e, 0)) {
          viewRec[o] = ch.viewAffine[2 * (m * 3)];
          viewRec[o + 1] = ch.viewAffine[2 * (m * 3) + 1];
          const cell = layout.elementData.subarray(12 * e + 8, 12 * e + 11);
          expand(map(0), VY, 1, 0, V.width, cell[0], cell[1] + cell[2] * V.height);
        }
        if (ch.presence[m] & 6) {
          const [cell, fresh] = this.chromaCell(map(1), map(2));
          viewRec[o + 2] = cell;
          for (const c of [1, 2]) {
            if (!((ch.presence[m] >> c) & 1)) continue;
            viewRec[o + 2 * c + 1] = ch.viewAffine[2 * (m * 3 + c)];
            viewRec[o + 2 * c + 2] = ch.viewAffine[2 * (m * 3 + c) + 1];
          }
          if (fresh) {
            const pg = Math.floor(cell / (CV.cols * CV.rows));
            while (this.chromaStage.length <= pg) this.chromaStage.push(new Uint8Array(2 * cpage));
            const q = cell % (CV.cols * CV.rows);
            const x = (q % CV.cols) * R;
            const y = Math.floor(q / CV.cols) * R;
            for (const c of [1, 2]) expand(map(c), this.chromaStage[pg], 2, c - 1, CV.cols * R, x, y);
          }
        }
      });
    });
    for (let p = 0; p < V.pages; p++) uploads.push({ target: 'viewY', layer: p * slots + slot, data: VY.slice(vpage * p, vpage * (p + 1)) });
    bytes += vpage * V.pages;
    // The new chroma cells: the rows of cells they lie in, page by page.
    const after = this.chromaCells.size;
    const perPage = CV.cols * CV.rows;
    for (let c0 = before; c0 < after;) {
      const pg = Math.floor(c0 / perPage);
      const c1 = Math.min(after, (pg + 1) * perPage);
      const r0 = Math.floor((c0 % perPage) / CV.cols);
      const r1 = Math.floor((c1 - 1 - pg * perPage) / CV.cols) + 1;
      const rowBytes = 2 * CV.cols * R * R;
      uploads.push({ target: 'viewC', page: pg, row: r0, rows: r1 - r0, cells: after, data: this.chromaStage[pg].slice(r0 * rowBytes, r1 * rowBytes) });
      bytes += (c1 - c0) * R * R * 2;
      c0 = c1;
    }
    uploads.push({ target: 'records', slot, surface: surfRec, view: viewRec });
    bytes += (surfRec.length + viewRec.length) * 4;
    last.viewY = VY;
    this.last = last;
    return { term: k, uploads, bytes, chromaSlot, chromaSlots: this.chromaSlots, chromaCells: after };
  }
  /** The load is over: drops the staging arrays. */
  release() {
    this.chromaStage = [];
    this.chromaCells = new Map();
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
    { what: 'the surface records', width: RECORD_ROW, height: layout.records.surfaceRows * layout.slots, layers: 1 },
    { what: 'the view records', width: RECORD_ROW, height: layout.records.viewRows * layout.slots, layers: 1 },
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
