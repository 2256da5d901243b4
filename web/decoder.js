// The archive's bytes to a model, written from format-spec/v2/spec.md (and
// ../v1 for 1.x files): the header and TOC, a push decoder that cuts the
// incoming bytes into chunks in TOC order, chunk verification (CRC-32C,
// zstd through a `decompress` hook) and the parsers of the manifest,
// geometry, coarse and term chunks. No DOM and no WebGL here, so it runs in
// a worker, in the page and under `node --test` alike.

export const MAGIC = [0x89, 0x4c, 0x46, 0x4d, 0x0d, 0x0a, 0x1a, 0x0a];
export const HEADER_LEN = 64;
export const TOC_ENTRY_LEN = 48;
export const KIND = { manifest: 1, geometry: 2, term: 3, coarse: 4 };
const NONE = 0xffffffff;
const MAX_CHUNK = 1 << 30;

/** Something in the bytes breaks the spec; `where` names the chunk. */
export class FormatError extends Error {
  constructor(message, where) {
    super(where ? `${where}: ${message}` : message);
    this.name = 'FormatError';
    this.where = where || null;
  }
}

// CRC-32C (Castagnoli, reflected 0x82F63B78), slicing by 8 bits.
const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let i = 0; i < 256; i++) {
    let c = i;
    for (let k = 0; k < 8; k++) c = c & 1 ? (c >>> 1) ^ 0x82f63b78 : c >>> 1;
    t[i] = c >>> 0;
  }
  return t;
})();

export function crc32c(bytes) {
  let c = 0xffffffff;
  for (let i = 0; i < bytes.length; i++) c = CRC_TABLE[(c ^ bytes[i]) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}

function view(bytes) {
  return new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
}

function u64(dv, off) {
  const lo = dv.getUint32(off, true);
  const hi = dv.getUint32(off + 4, true);
  // Offsets beyond 2^53 cannot be addressed by a reader here anyway.
  if (hi > 0x1fffff) throw new FormatError('a 64-bit field exceeds 2^53');
  return hi * 0x100000000 + lo;
}

/** The 64-byte header; throws FormatError on a bad magic, checksum, version or count. */
export function parseHeader(bytes) {
  if (bytes.length < HEADER_LEN) throw new FormatError(`${bytes.length} bytes: shorter than the 64-byte header`);
  for (let i = 0; i < 8; i++) {
    if (bytes[i] !== MAGIC[i]) throw new FormatError('not an lfm archive (bad magic)', 'header');
  }
  const dv = view(bytes);
  const stored = dv.getUint32(60, true);
  const actual = crc32c(bytes.subarray(0, 60));
  if (stored !== actual) throw new FormatError('header checksum mismatch', 'header');
  const major = dv.getUint16(8, true);
  const minor = dv.getUint16(10, true);
  if (major !== 1 && major !== 2) {
    throw new FormatError(`archive version ${major}.${minor}: this reader reads 1.x and 2.x`, 'header');
  }
  const chunks = dv.getUint32(16, true);
  if (chunks < 2 || chunks > 65536) throw new FormatError(`chunk count ${chunks} outside 2..65536`, 'header');
  const fileLength = u64(dv, 24);
  if (fileLength < HEADER_LEN + TOC_ENTRY_LEN * chunks) {
    throw new FormatError(`file length ${fileLength} shorter than its header and TOC`, 'header');
  }
  return {
    major,
    minor,
    chunks,
    tocCrc: dv.getUint32(20, true),
    fileLength,
    terms: dv.getUint16(32, true),
    groups: dv.getUint16(34, true),
    bodyStart: HEADER_LEN + TOC_ENTRY_LEN * chunks,
  };
}

/** The TOC entries, checked as the spec's *Table of contents* says. */
export function parseToc(header, bytes) {
  const len = TOC_ENTRY_LEN * header.chunks;
  if (bytes.length < len) throw new FormatError('TOC truncated', 'TOC');
  const toc = bytes.subarray(0, len);
  if (crc32c(toc) !== header.tocCrc) throw new FormatError('TOC checksum mismatch (no chunk is usable)', 'TOC');
  const dv = view(toc);
  const entries = [];
  let expect = header.bodyStart;
  for (let i = 0; i < header.chunks; i++) {
    const o = i * TOC_ENTRY_LEN;
    const e = {
      index: i,
      kind: dv.getUint16(o, true),
      codec: dv.getUint16(o + 2, true),
      term: dv.getUint16(o + 4, true),
      group: dv.getUint16(o + 6, true),
      offset: u64(dv, o + 8),
      stored: u64(dv, o + 16),
      raw: u64(dv, o + 24),
      crc: dv.getUint32(o + 32, true),
    };
    e.end = e.offset + e.stored;
    if (e.offset !== expect) throw new FormatError(`chunk ${i} starts at ${e.offset}, not ${expect}`, 'TOC');
    if (e.raw > MAX_CHUNK) throw new FormatError(`chunk ${i} decodes to more than 1 GiB`, 'TOC');
    expect = e.end;
    entries.push(e);
  }
  if (expect !== header.fileLength) {
    throw new FormatError(`chunks end at ${expect}, the header says ${header.fileLength}`, 'TOC');
  }
  if (entries[0].kind !== KIND.manifest || entries[1].kind !== KIND.geometry) {
    throw new FormatError('entries 0 and 1 must be the manifest and the geometry', 'TOC');
  }
  // Term chunks in (term, group) order, one per group for every term.
  let next = 0;
  for (let i = 2; i < entries.length; i++) {
    const e = entries[i];
    if (e.kind === KIND.manifest || e.kind === KIND.geometry) throw new FormatError(`a second kind-${e.kind} chunk at ${i}`, 'TOC');
    if (e.kind === KIND.coarse && header.major >= 2 && i !== 2) throw new FormatError(`a coarse chunk at entry ${i}`, 'TOC');
    if (e.kind !== KIND.term) continue;
    const term = Math.floor(next / header.groups) + 1;
    const group = next % header.groups;
    if (e.term !== term || e.group !== group) {
      throw new FormatError(`entry ${i} is term ${e.term} group ${e.group}, expected term ${term} group ${group}`, 'TOC');
    }
    next++;
  }
  if (next !== header.terms * header.groups) {
    throw new FormatError(`${next} term chunks for ${header.terms} terms × ${header.groups} groups`, 'TOC');
  }
  return entries;
}

/** What a chunk is, for messages: "term 2 group 3", "geometry". */
export function chunkName(e) {
  switch (e.kind) {
    case KIND.manifest: return 'manifest chunk';
    case KIND.geometry: return 'geometry chunk';
    case KIND.coarse: return 'coarse chunk';
    case KIND.term: return `term ${e.term} group ${e.group} chunk`;
    default: return `chunk ${e.index} (kind ${e.kind})`;
  }
}

/** Byte ranges by term: [start, end) of term k's chunks (k from 1), and of the head. */
export function termRanges(toc) {
  const ranges = [];
  for (const e of toc) {
    if (e.kind !== KIND.term) continue;
    const r = ranges[e.term - 1];
    if (r) r.end = e.end;
    else ranges[e.term - 1] = { start: e.offset, end: e.end };
  }
  return ranges;
}

/**
 * Checks a chunk's stored bytes and decodes them: CRC-32C, then zstd for
 * codec 1 through `decompress(bytes, rawLength)` (a Promise or a value).
 */
export async function openChunk(entry, stored, decompress) {
  const where = chunkName(entry);
  if (stored.length !== entry.stored) throw new FormatError(`${stored.length} bytes, the TOC says ${entry.stored}`, where);
  if (crc32c(stored) !== entry.crc) throw new FormatError('checksum mismatch (CRC-32C)', where);
  if (entry.codec === 0) {
    if (entry.raw !== entry.stored) throw new FormatError('stored chunk whose lengths differ', where);
    return stored;
  }
  if (entry.codec !== 1) throw new FormatError(`unknown codec ${entry.codec}`, where);
  let raw;
  try {
    raw = await decompress(stored, entry.raw);
  } catch (err) {
    throw new FormatError(`zstd: ${err && err.message ? err.message : err}`, where);
  }
  if (raw.length !== entry.raw) throw new FormatError(`decodes to ${raw.length} bytes, the TOC says ${entry.raw}`, where);
  return raw;
}

// A cursor over a chunk's decoded bytes.
class Reader {
  constructor(bytes, where) {
    this.b = bytes;
    this.dv = view(bytes);
    this.o = 0;
    this.where = where;
  }
  need(n, what) {
    if (this.o + n > this.b.length) throw new FormatError(`ends inside ${what}`, this.where);
  }
  u32(what) {
    this.need(4, what);
    const v = this.dv.getUint32(this.o, true);
    this.o += 4;
    return v;
  }
  // n little-endian values into a fresh (aligned) typed array.
  array(n, Type, get, what) {
    this.need(4 * n, what);
    const out = new Type(n);
    for (let i = 0; i < n; i++) out[i] = get.call(this.dv, this.o + 4 * i, true);
    this.o += 4 * n;
    return out;
  }
  f32s(n, what) {
    return this.array(n, Float32Array, DataView.prototype.getFloat32, what);
  }
  u32s(n, what) {
    return this.array(n, Uint32Array, DataView.prototype.getUint32, what);
  }
  bytes(n, what) {
    this.need(n, what);
    const out = this.b.subarray(this.o, this.o + n);
    this.o += n;
    return out;
  }
  align4() {
    this.o += (4 - (this.o % 4)) % 4;
  }
}

function finite(a, what, where) {
  for (let i = 0; i < a.length; i++) {
    if (!Number.isFinite(a[i])) throw new FormatError(`${what} not finite`, where);
  }
}

export function parseManifest(bytes) {
  let m;
  try {
    m = JSON.parse(new TextDecoder().decode(bytes));
  } catch (err) {
    throw new FormatError(`not JSON: ${err.message}`, 'manifest chunk');
  }
  if (m === null || typeof m !== 'object') throw new FormatError('not a JSON object', 'manifest chunk');
  const colour = m.colour_space;
  if (colour !== 'linear-ycrcb-bt601' && colour !== 'linear-rgb') {
    throw new FormatError(`unknown colour_space ${JSON.stringify(colour)}`, 'manifest chunk');
  }
  return m;
}

// Texels of a triangle of size class s; the index of texel (i, j).
export const texelCount = (s) => (s * (s + 1)) / 2;
export const texelIndex = (s, i, j) => j * s - (j * (j - 1)) / 2 + i;

/** Atlas of a group: n triangles of class s (spec *Atlas*). */
export function atlasOf(n, s) {
  const cols = Math.min(Math.floor(4096 / (3 * s)), Math.max(n, 1));
  const rows = Math.min(Math.floor(4096 / s), Math.max(Math.ceil(n / cols), 1));
  const pages = n === 0 ? 0 : Math.ceil(n / (cols * rows));
  return { cols, rows, pages, width: 3 * s * cols, height: s * rows };
}

/** Disc cells of an R × R view map: per row v, lo(v)..hi(v), and D. */
export function discRows(r) {
  const lo = new Int32Array(r);
  const hi = new Int32Array(r);
  const start = new Int32Array(r);
  let d = 0;
  for (let v = 0; v < r; v++) {
    const b = 2 * v + 1 - r;
    lo[v] = -1;
    for (let u = 0; u < r; u++) {
      const a = 2 * u + 1 - r;
      if (a * a + b * b <= r * r) {
        if (lo[v] < 0) lo[v] = u;
        hi[v] = u;
      }
    }
    start[v] = d;
    d += hi[v] - lo[v] + 1;
  }
  return { lo, hi, start, count: d };
}

/** The geometry chunk (spec *Geometry chunk*), with the derived per-group lists. */
export function parseGeometry(bytes, header) {
  const where = 'geometry chunk';
  const r = new Reader(bytes, where);
  const V = r.u32('counts');
  const F = r.u32('counts');
  const E = r.u32('counts');
  const P = r.u32('counts');
  const R = r.u32('counts');
  const C = r.u32('counts');
  if (P > 1) throw new FormatError(`partition ${P}`, where);
  if (R < 1 || R > 1024) throw new FormatError(`view_res ${R} outside 1..1024`, where);
  if (C < 1) throw new FormatError('no size classes', where);
  if (C !== header.groups) throw new FormatError(`${C} size classes, the header says ${header.groups} groups`, where);
  // Bound the counts by the bytes before allocating for them.
  if (V * 24 + F * 73 > bytes.length) throw new FormatError(`${V} vertices and ${F} triangles do not fit in ${bytes.length} bytes`, where);
  const classes = r.u32s(C, 'size classes');
  for (let i = 0; i < C; i++) {
    if (classes[i] < 1 || classes[i] > 1024 || (i > 0 && classes[i] <= classes[i - 1])) {
      throw new FormatError('size classes must increase within 1..1024', where);
    }
  }
  const positions = r.f32s(3 * V, 'positions');
  finite(positions, 'a position', where);
  const normals = r.f32s(3 * V, 'normals');
  finite(normals, 'a normal', where);
  const triangles = r.u32s(3 * F, 'triangles');
  for (let i = 0; i < 3 * F; i++) if (triangles[i] >= V) throw new FormatError(`triangle ${Math.floor(i / 3)} names vertex ${triangles[i]} of ${V}`, where);
  const triClass = r.bytes(F, 'triangle classes').slice();
  for (let t = 0; t < F; t++) if (triClass[t] >= C) throw new FormatError(`triangle ${t} has class ${triClass[t]} of ${C}`, where);
  r.align4();
  const triElements = r.u32s(3 * F, 'triangle elements');
  for (let i = 0; i < 3 * F; i++) {
    if (triElements[i] !== NONE && triElements[i] >= E) throw new FormatError(`triangle ${Math.floor(i / 3)} names element ${triElements[i]} of ${E}`, where);
  }
  const triSlots = r.u32s(3 * F, 'triangle slots');
  const place = r.u32s(4 * F, 'atlas places');
  if (E * 68 > bytes.length - r.o) throw new FormatError(`${E} elements do not fit`, where);
  const elements = [];
  for (let e = 0; e < E; e++) {
    const n = r.u32('element');
    const rows = r.u32('element');
    const frame = r.f32s(9, 'element frame');
    finite(frame, `element ${e}'s frame`, where);
    const centre = r.f32s(3, 'element centre');
    finite(centre, `element ${e}'s centre`, where);
    const viewGroup = r.u32('element');
    const viewRank = r.u32('element');
    if (viewGroup >= C) throw new FormatError(`element ${e} has view group ${viewGroup}`, where);
    if (n > F) throw new FormatError(`element ${e} lists ${n} triangles of ${F}`, where);
    const tris = r.u32s(n, 'element triangles');
    const offsets = r.u32s(n, 'element texel offsets');
    let sum = 0;
    for (let i = 0; i < n; i++) {
      if (tris[i] >= F || (i > 0 && tris[i] <= tris[i - 1])) throw new FormatError(`element ${e}'s triangles must increase below ${F}`, where);
      if (offsets[i] !== sum) throw new FormatError(`element ${e}'s texel offsets do not add up`, where);
      sum += texelCount(classes[triClass[tris[i]]]);
    }
    if (sum !== rows) throw new FormatError(`element ${e} has ${rows} rows, its triangles ${sum} texels`, where);
    elements.push({ n, rows, x: frame.subarray(0, 3), y: frame.subarray(3, 6), z: frame.subarray(6, 9), centre, viewGroup, viewRank, tris, offsets });
  }
  if (r.o !== bytes.length) throw new FormatError(`${bytes.length - r.o} bytes after the last element`, where);

  // Per group: its triangles by rank (the atlas order) and its view elements by view rank.
  const groups = [];
  for (let g = 0; g < C; g++) groups.push({ s: classes[g], triangles: [], elements: [] });
  for (let t = 0; t < F; t++) groups[triClass[t]].triangles.push(t);
  for (let e = 0; e < E; e++) groups[elements[e].viewGroup].elements.push(e);
  for (const [g, grp] of groups.entries()) {
    grp.atlas = atlasOf(grp.triangles.length, grp.s);
    const per = grp.atlas.cols * grp.atlas.rows;
    grp.triangles.forEach((t, rank) => {
      const p = Math.floor(rank / per);
      const q = rank % per;
      const x = 3 * grp.s * (q % grp.atlas.cols);
      const y = grp.s * Math.floor(q / grp.atlas.cols);
      const got = place.subarray(4 * t, 4 * t + 4);
      if (got[0] !== p || got[1] !== x || got[2] !== y || got[3] !== rank) {
        throw new FormatError(`triangle ${t}'s atlas place disagrees with the atlas rule`, where);
      }
    });
    grp.elements.forEach((e, rank) => {
      if (elements[e].viewRank !== rank) throw new FormatError(`element ${e}'s view rank is not ${rank}`, where);
    });
    // The view group is the highest class among the element's triangles.
    for (const e of grp.elements) {
      const el = elements[e];
      let want = 0;
      for (const t of el.tris) want = Math.max(want, triClass[t]);
      if (want !== g) throw new FormatError(`element ${e} has view group ${g}, its triangles say ${want}`, where);
    }
  }
  // Slot positions: that element's list must hold the triangle there.
  for (let t = 0; t < F; t++) {
    for (let k = 0; k < 3; k++) {
      const e = triElements[3 * t + k];
      if (e === NONE) continue;
      const pos = triSlots[3 * t + k];
      if (pos >= elements[e].n || elements[e].tris[pos] !== t) throw new FormatError(`triangle ${t} slot ${k}: element ${e} does not list it at ${pos}`, where);
    }
  }
  // Bounding sphere: the box's centre and the farthest vertex from it.
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (let v = 0; v < V; v++) {
    for (let a = 0; a < 3; a++) {
      lo[a] = Math.min(lo[a], positions[3 * v + a]);
      hi[a] = Math.max(hi[a], positions[3 * v + a]);
    }
  }
  const centre = V ? lo.map((l, a) => 0.5 * (l + hi[a])) : [0, 0, 0];
  let radius = 0;
  for (let v = 0; v < V; v++) {
    const d = Math.hypot(positions[3 * v] - centre[0], positions[3 * v + 1] - centre[1], positions[3 * v + 2] - centre[2]);
    radius = Math.max(radius, d);
  }
  return {
    V, F, E, partition: P === 0 ? 'edge' : 'vertex', viewRes: R, classes, positions, normals, triangles,
    triClass, triElements, triSlots, place, elements, groups,
    bounds: { centre, radius: radius > 0 ? radius : 1 },
    disc: header.major >= 2 ? discRows(R) : null,
  };
}

/** The coarse chunk: per vertex, sRGB bytes. */
export function parseCoarse(bytes, geometry) {
  const where = 'coarse chunk';
  const r = new Reader(bytes, where);
  const v = r.u32('vertex count');
  if (v !== geometry.V) throw new FormatError(`${v} vertices, the geometry has ${geometry.V}`, where);
  if (bytes.length !== 4 + 3 * v) throw new FormatError(`${bytes.length} bytes for ${v} vertices`, where);
  return bytes.slice(4);
}

/** One term chunk (spec *Term chunk*): views into its bytes. */
export function parseTerm(bytes, entry, geometry) {
  const where = chunkName(entry);
  const grp = geometry.groups[entry.group];
  const r = new Reader(bytes, where);
  const nt = grp.triangles.length;
  const ne = grp.elements.length;
  const { width: W, height: H, pages: P } = grp.atlas;
  const got = [r.u32('counts'), r.u32('counts'), r.u32('counts'), r.u32('counts'), r.u32('counts'), r.u32('counts')];
  const want = [nt, ne, grp.s, W, H, P];
  if (got.some((v, i) => v !== want[i])) throw new FormatError(`counts ${got.join(',')} where the geometry gives ${want.join(',')}`, where);
  const R = geometry.viewRes;
  const D = geometry.disc ? geometry.disc.count : R * R;
  const surface = r.bytes(3 * P * H * W, 'surface texels');
  const surfaceAffine = r.f32s(nt * 18, 'surface scale and bias');
  finite(surfaceAffine, 'a surface scale or bias', where);
  const presence = r.bytes(ne, 'view presence');
  r.align4();
  const views = r.bytes(ne * 3 * D, 'view texels');
  const viewAffine = r.f32s(ne * 6, 'view scale and bias');
  finite(viewAffine, 'a view scale or bias', where);
  if (r.o !== bytes.length) throw new FormatError(`${bytes.length - r.o} bytes after the view scales`, where);
  return { term: entry.term, group: entry.group, surface, surfaceAffine, presence, views, viewAffine, D };
}

/**
 * Cuts a byte stream (from offset 0, or resumed at a chunk boundary) into
 * the header, the TOC and whole chunks, in TOC order. `push` returns what
 * became complete; only the chunk in progress is buffered.
 */
export class PushDecoder {
  constructor() {
    this.reset();
  }
  reset() {
    this.offset = 0; // bytes consumed from the file's start
    this.pending = [];
    this.pendingLen = 0;
    this.header = null;
    this.toc = null;
    this.next = 0; // next TOC entry to emit
  }
  /** Where the next byte pushed must come from: the end of the last whole piece. */
  get resumeAt() {
    return this.offset;
  }
  /** Drops a partial piece, so that bytes can be pushed again from `resumeAt`. */
  dropPartial() {
    this.pending = [];
    this.pendingLen = 0;
  }
  get done() {
    return this.toc !== null && this.next >= this.toc.length;
  }
  take(n) {
    // Concatenate the pending pieces' first n bytes.
    const out = new Uint8Array(n);
    let o = 0;
    while (o < n) {
      const p = this.pending[0];
      const k = Math.min(p.length, n - o);
      out.set(p.subarray(0, k), o);
      o += k;
      if (k === p.length) this.pending.shift();
      else this.pending[0] = p.subarray(k);
    }
    this.pendingLen -= n;
    this.offset += n;
    return out;
  }
  /** Feeds bytes; returns events {type: 'header'|'toc'|'chunk', …}. Throws FormatError. */
  push(bytes) {
    const events = [];
    if (bytes.length) {
      this.pending.push(bytes);
      this.pendingLen += bytes.length;
    }
    for (;;) {
      if (!this.header) {
        if (this.pendingLen < HEADER_LEN) break;
        this.header = parseHeader(this.take(HEADER_LEN));
        events.push({ type: 'header', header: this.header });
      } else if (!this.toc) {
        const n = TOC_ENTRY_LEN * this.header.chunks;
        if (this.pendingLen < n) break;
        this.toc = parseToc(this.header, this.take(n));
        events.push({ type: 'toc', toc: this.toc });
      } else if (this.next < this.toc.length) {
        const e = this.toc[this.next];
        if (this.pendingLen < e.stored) break;
        const stored = this.take(e.stored);
        this.next++;
        events.push({ type: 'chunk', entry: e, stored });
      } else {
        if (this.pendingLen) {
          events.push({ type: 'note', note: `${this.pendingLen} bytes beyond the file length ignored` });
          this.pending = [];
          this.pendingLen = 0;
        }
        break;
      }
    }
    return events;
  }
}
