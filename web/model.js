// The decoded archive in the layout the WebGL2 renderer draws from, built
// once at the geometry and filled term by term. Data only (typed arrays), so
// it runs in the worker and under `node --test`.
//
// The maps stay at the precision they are stored at and hold each texel
// once: 8-bit texels, each map's scale and bias in a record texture, and the
// shader does the spec's bilinear taps itself (four texelFetch per tap), so
// nothing is stored twice for the hardware's filter. Textures (our own
// layout, the native renderer's: src/render/atlas.rs):
// - per size group, an R8 2D array of luma surface texels with `pages ×
//   slots` layers (layer = page · slots + slot), and an RG8 array of chroma
//   texels with `pages × chroma slots` layers, a chroma slot only for a term
//   that carries chroma. A triangle's three slots are patches 3·rank + slot;
//   two consecutive patches share an s × (s + 1) rectangle, the first with
//   texel (i, j) at column i, row j, the second turned half a turn, at
//   column s − 1 − i, row s − j;
// - an R8 2D array of luma view texels, one strip per element (R texels
//   wide, the stored cells — the disc's, or all R² before version 2 — in
//   order, cell k at column k mod R, row k div R), layer = page · slots +
//   slot; the shader finds cell (u, v) from a row table (`view.rows`);
// - an RG8 2D array of chroma view strips, one per distinct (Cr, Cb) pair of
//   maps (a shared chroma codebook makes them few), strip = page, row, column;
// - float records, term-major, rows of RECORD_ROW texels: for every term
//   RG32F luma records, per triangle and slot one (surface scale and bias of
//   Y), per element one (view scale and bias of Y); for the terms with
//   chroma RGBA32F ones in chroma-slot blocks, per triangle and slot one
//   (surface scale and bias of Cr, Cb), per element two (its chroma view
//   strip, or −1; view scale and bias of Cr, Cb). A term's chroma slot (or
//   −1) is in its texel of an R32F term table.
// Slot n of an element and channel holds its n-th term in that channel (the
// spec's *Assembling the model*), so a K-term draw reads slots 0 … K−1.

import { FormatError, texelIndex } from './decoder.js';

const NONE = 0xffffffff;
// Floats per drawn vertex: position 3, corner 1, the three slots' patches (x, y, page, turned).
export const FLOATS = 16;
// Ints per drawn vertex: the three slots' elements and the triangle.
export const INTS = 4;
// Record textures are rows of this many RGBA32F texels.
export const RECORD_ROW = 1024;
// Atlas pages: 2048 is every WebGL2's guaranteed texture size.
export const VIEW_PAGE = 2048;
export const SURFACE_PAGE = 2048;

/** Cells of w × h texels laid row by row into pages of `side`: columns, rows, pages. */
function grid(items, w, h, side) {
  const cols = Math.min(Math.max(1, Math.floor(side / w)), Math.max(items, 1));
  const rows = Math.min(Math.max(1, Math.floor(side / h)), Math.max(Math.ceil(items / cols), 1));
  return { cols, rows, pages: Math.max(1, Math.ceil(items / (cols * rows))) };
}

/** Patch q of a size group laid by `groupLayout`: [page, x, y, turned]. */
export function patchOf(L, q) {
  const per = L.cols * L.rows;
  const r = Math.floor(q / 2);
  const k = r % per;
  return [Math.floor(r / per), (k % L.cols) * L.s, Math.floor(k / L.cols) * (L.s + 1), q % 2];
}

/** The texel of lattice texel (i, j) of a patch at (x, y), turned or not. */
export function patchTexel(s, x, y, turned, i, j) {
  return turned ? [x + s - 1 - i, y + s - j] : [x + i, y + j];
}

/**
 * The spec's surface tap (i, j) stepped back onto the triangle (the larger
 * index first, one step at a time), in the closed form the shader uses: the
 * e steps all go to i while it stays the larger, all to j while j stays
 * larger, and otherwise they end balanced at i = ⌊(s − 1) / 2⌋.
 */
export function stepBack(s, i, j) {
  const S = s - 1;
  const a = Math.min(i, S);
  const b = Math.min(j, S);
  const e = a + b - S;
  if (e <= 0) return [a, b];
  if (a + 1 >= b + e) return [a - e, b];
  if (b >= a + e) return [a, b - e];
  return [S >> 1, S - (S >> 1)];
}

/**
 * Where view-map cell (u, v) lies in a strip: [column, row] (the spec's
 * expansion of the disc), by the shader's rule: clamped onto the row's
 * stored cells, then along the strip, wrapping at most once.
 */
export function stripPlace(view, R, u, v) {
  const [lo, col, row] = view.rows.subarray(4 * v, 4 * v + 3);
  const x = col + Math.min(Math.max(u, lo), R - 1 - lo) - lo;
  return x < R ? [x, row] : [x - R, row + 1];
}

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
  const { groups, elements, triangles, triElements, positions } = geometry;
  const R = geometry.viewRes;
  const E = elements.length;
  // Per row v of a view map, as the shader reads it (RGBA texels): lo(v),
  // and the strip column and row of cell (lo(v), v).
  const disc = geometry.disc;
  const D = disc ? disc.count : R * R;
  const rowTable = new Float32Array(4 * R);
  for (let v = 0; v < R; v++) {
    const start = disc ? disc.start[v] : v * R;
    rowTable.set([disc ? disc.lo[v] : 0, start % R, Math.floor(start / R)], 4 * v);
  }
  const strip = Math.ceil(D / R);
  const vg = grid(E, R, strip, VIEW_PAGE);
  const view = {
    cols: vg.cols,
    rows: rowTable,
    strip,
    stored: D,
    width: vg.cols * R,
    height: vg.rows * strip,
    pages: vg.pages,
  };
  // Per element: frame x, y and its view strip (x, y, page), one RGBA32F texel each.
  const elementData = new Float32Array(Math.max(E, 1) * 12);
  for (let e = 0; e < E; e++) {
    const el = elements[e];
    const q = e % (vg.cols * vg.rows);
    elementData.set([el.x[0], el.x[1], el.x[2], 0, el.y[0], el.y[1], el.y[2], 0,
      (q % vg.cols) * R, Math.floor(q / vg.cols) * strip, Math.floor(e / (vg.cols * vg.rows)), 0], 12 * e);
  }
  const out = [];
  for (const grp of groups) {
    const n = grp.triangles.length;
    const s = grp.s;
    // Two patches per s × (s + 1) rectangle.
    const L = { s, ...grid(Math.ceil((3 * n) / 2), s, s + 1, SURFACE_PAGE) };
    // Per vertex: position 3, corner 1, slot patches 3 × (x, y, page, turned).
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
          const [page, x, y, turned] = patchOf(L, 3 * rank + k);
          floats.set([x, y, page, turned], o + 4 + 4 * k);
        }
        ints.set(used, (rank * 3 + c) * INTS);
        ints[(rank * 3 + c) * INTS + 3] = t;
      }
    });
    out.push({ s, cols: L.cols, rows: L.rows, width: L.cols * s, height: L.rows * (s + 1), pages: n ? L.pages : 0, triangles: n, floats, ints });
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
    // Chroma view strips: the view atlas's columns, pages of `rows` rows.
    chromaView: { cols: Math.max(1, Math.floor(VIEW_PAGE / R)), rows: Math.max(1, Math.floor(VIEW_PAGE / strip)) },
    // Rows of records per term (luma) or chroma slot: a texel per triangle
    // slot; one per element for luma, two for chroma.
    records: {
      surfaceRows: Math.max(1, Math.ceil((N * 3) / RECORD_ROW)),
      viewRows: Math.max(1, Math.ceil(E / RECORD_ROW)),
      viewChromaRows: Math.max(1, Math.ceil((E * 2) / RECORD_ROW)),
    },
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
    this.chromaSlots = 0; // chroma surface slots handed out, in term order
    this.chromaCells = new Map(); // (Cr, Cb) view bytes → cell
    this.chromaStage = []; // chroma view pages (RG8), kept to upload whole rows
    // The last term's arrays, for tests: per group Y and CrCb, views Y, records.
    this.last = null;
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
    const records = {
      surfaceY: new Float32Array(rec.surfaceRows * RECORD_ROW * 2),
      viewY: new Float32Array(rec.viewRows * RECORD_ROW * 2),
      surfaceC: hasChroma ? new Float32Array(rec.surfaceRows * RECORD_ROW * 4) : null,
      viewC: hasChroma ? new Float32Array(rec.viewChromaRows * RECORD_ROW * 4) : null,
    };
    const last = { surfaceY: [], surfaceC: [], viewY: null, records, chromaSlot };
    // Surface patches: each triangle's lattice from the chunk's atlas into its patches.
    chunks.forEach((ch, gi) => {
      const grp = g.groups[gi];
      const L = layout.groups[gi];
      if (!L.pages) return;
      const s = grp.s;
      const A = grp.atlas; // the chunk's own atlas (spec *Atlas*)
      const apage = A.width * A.height;
      const aplane = apage * A.pages; // bytes per channel plane in the chunk
      const page = L.width * L.height;
      const plane = page * L.pages;
      const Y = new Uint8Array(plane);
      const C = hasChroma ? new Uint8Array(2 * plane) : null;
      grp.triangles.forEach((t, r) => {
        const p = g.place[4 * t];
        const x0 = g.place[4 * t + 1];
        const y0 = g.place[4 * t + 2];
        for (let j = 0; j < 3; j++) {
          const e = g.triElements[3 * t + j];
          if (e === NONE) continue;
          const o = t * 3 + j;
          for (let c = 0; c < 3; c++) {
            if (!present(e, c)) continue;
            const a = 2 * ((r * 3 + j) * 3 + c);
            // Scale per unit of the texture's 0–1 (the byte over 255), bias.
            const [to, at] = c === 0 ? [records.surfaceY, 2 * o] : [records.surfaceC, 4 * o + 2 * (c - 1)];
            to[at] = ch.surfaceAffine[a];
            to[at + 1] = ch.surfaceAffine[a + 1];
            const from = c * aplane + p * apage + y0 * A.width + x0 + j * s;
            const [pg, px, py, turned] = patchOf(L, 3 * r + j);
            for (let jj = 0; jj < s; jj++) {
              for (let ii = 0; ii < s - jj; ii++) {
                const q = ch.surface[from + jj * A.width + ii];
                const [x, y] = patchTexel(s, px, py, turned, ii, jj);
                const at = pg * page + y * L.width + x;
                if (c === 0) Y[at] = q;
                else C[2 * at + c - 1] = q;
              }
            }
          }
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
    // View maps as stored (the chunk's cells are the strip's, in order):
    // luma in the element's strip of this slot, chroma in the strip of its
    // (Cr, Cb) pair.
    const R = g.viewRes;
    const V = layout.view;
    const CV = layout.chromaView;
    const H = V.strip;
    const vpage = V.width * V.height;
    const cpage = CV.cols * R * CV.rows * H;
    const VY = new Uint8Array(vpage * V.pages);
    const expand = (src, dst, stride, off, width, x, y) => {
      for (let k = 0; k < V.stored; k++) dst[stride * ((y + Math.floor(k / R)) * width + x + (k % R)) + off] = src[k];
    };
    const before = this.chromaCells.size;
    chunks.forEach((ch, gi) => {
      g.groups[gi].elements.forEach((e, m) => {
        const map = (c) => ch.views.subarray((m * 3 + c) * ch.D, (m * 3 + c + 1) * ch.D);
        if (records.viewC) records.viewC[8 * e] = -1;
        if ((ch.presence[m] & 1) && present(e, 0)) {
          records.viewY[2 * e] = ch.viewAffine[2 * (m * 3)];
          records.viewY[2 * e + 1] = ch.viewAffine[2 * (m * 3) + 1];
          const cell = layout.elementData.subarray(12 * e + 8, 12 * e + 11);
          expand(map(0), VY, 1, 0, V.width, cell[0], cell[1] + cell[2] * V.height);
        }
        if (ch.presence[m] & 6) {
          const [cell, fresh] = this.chromaCell(map(1), map(2));
          const o = 8 * e;
          records.viewC[o] = cell;
          for (const c of [1, 2]) {
            if (!((ch.presence[m] >> c) & 1)) continue;
            records.viewC[o + 2 * c - 1] = ch.viewAffine[2 * (m * 3 + c)];
            records.viewC[o + 2 * c] = ch.viewAffine[2 * (m * 3 + c) + 1];
          }
          if (fresh) {
            const pg = Math.floor(cell / (CV.cols * CV.rows));
            while (this.chromaStage.length <= pg) this.chromaStage.push(new Uint8Array(2 * cpage));
            const q = cell % (CV.cols * CV.rows);
            const x = (q % CV.cols) * R;
            const y = Math.floor(q / CV.cols) * H;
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
      const rowBytes = 2 * CV.cols * R * H;
      uploads.push({ target: 'viewC', page: pg, row: r0, rows: r1 - r0, cells: after, data: this.chromaStage[pg].slice(r0 * rowBytes, r1 * rowBytes) });
      bytes += (c1 - c0) * R * H * 2;
      c0 = c1;
    }
    uploads.push({ target: 'records', slot, chromaSlot, ...records });
    bytes += Object.values(records).reduce((n, a) => n + (a ? a.length * 4 : 0), 0);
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
    { what: 'the view records', width: RECORD_ROW, height: layout.records.viewChromaRows * layout.slots, layers: 1 },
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
