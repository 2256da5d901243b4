// Unit tests of the viewer's reader, under `node --test` with no browser:
// the format fixtures decode; the spec's worked example comes out of the
// texture layout the renderer samples; the push decoder is indifferent to
// how the bytes are split; a flipped bit is reported by chunk; the loader
// reads head, geometry and one range per term, and restarts once on a
// changed ETag.

import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { dirname, join } from 'node:path';
import { PushDecoder, crc32c, openChunk, parseGeometry, parseManifest, parseTerm, parseHeader, KIND } from '../decoder.js';
import { TermAssembler, checkLimits, layoutModel, fromHalf, toHalf, patchOf, patchTexel, stepBack, stripPlace } from '../model.js';
import { DecodeSession, decompress } from '../session.js';
import { Loader } from '../archive.js';
import { FetchSource, MemorySource, parseContentRange } from '../source.js';

const here = dirname(fileURLToPath(import.meta.url));
const fixture = (name) => new Uint8Array(readFileSync(join(here, '../../format-spec/fixtures', name)));

/**
 * What the renderer's textures hold, applied from the assembler's uploads as
 * renderer.js applies them: R8/RG8 bytes by layer, records by slot.
 */
class Mirror {
  constructor(layout) {
    this.layout = layout;
    this.surfY = layout.groups.map(() => new Map()); // layer → bytes
    this.surfC = layout.groups.map(() => new Map()); // `page:chromaSlot` → bytes
    this.viewY = new Map(); // layer → bytes
    this.viewC = new Map(); // page → bytes
    this.records = []; // slot → { surface, view }
  }
  apply(uploads) {
    const CV = this.layout.chromaView;
    const R = this.layout.viewRes;
    const H = this.layout.view.strip;
    for (const u of uploads) {
      if (u.target === 'surfaceY') this.surfY[u.group].set(u.layer, u.data);
      else if (u.target === 'surfaceC') this.surfC[u.group].set(`${u.page}:${u.chromaSlot}`, u.data);
      else if (u.target === 'viewY') this.viewY.set(u.layer, u.data);
      else if (u.target === 'viewC') {
        if (!this.viewC.has(u.page)) this.viewC.set(u.page, new Uint8Array(2 * CV.cols * R * CV.rows * H));
        this.viewC.get(u.page).set(u.data, u.row * 2 * CV.cols * R * H);
      } else if (u.target === 'records') this.records[u.slot] = u;
    }
  }
  /** Everything, as plain arrays, for deepEqual. */
  dump() {
    const m = (map) => [...map.entries()].sort((a, b) => String(a[0]).localeCompare(String(b[0]))).map(([k, v]) => [k, Array.from(v)]);
    return {
      surfY: this.surfY.map(m),
      surfC: this.surfC.map(m),
      viewY: m(this.viewY),
      viewC: m(this.viewC),
      records: this.records.map((r) => r && [r.chromaSlot, ...[r.surfaceY, r.viewY, r.surfaceC, r.viewC].map((a) => a && Array.from(a))]),
    };
  }
}

/** Decodes a whole archive by hand, keeping what the GPU would hold. */
async function decodeAll(bytes, split = bytes.length) {
  const d = new PushDecoder();
  let header;
  let manifest;
  let geometry;
  let layout;
  let asm;
  let gpu;
  const terms = [];
  for (let o = 0; o < bytes.length; o += split) {
    for (const ev of d.push(bytes.subarray(o, o + split))) {
      if (ev.type === 'header') header = ev.header;
      if (ev.type !== 'chunk') continue;
      const raw = await openChunk(ev.entry, ev.stored, decompress);
      if (ev.entry.kind === KIND.manifest) manifest = parseManifest(raw);
      else if (ev.entry.kind === KIND.geometry) {
        geometry = parseGeometry(raw, header);
        geometry.declaredTerms = header.terms;
        layout = layoutModel(geometry, manifest, header.terms);
        asm = new TermAssembler(geometry, layout);
        gpu = new Mirror(layout);
      } else if (ev.entry.kind === KIND.term) {
        const done = asm.add(parseTerm(raw, ev.entry, geometry));
        if (done) {
          terms.push(done.term);
          gpu.apply(done.uploads);
        }
      }
    }
  }
  return { d, header, manifest, geometry, layout, asm, gpu, terms };
}

test('crc32c matches the spec check value', () => {
  assert.equal(crc32c(new TextEncoder().encode('123456789')), 0xe3069283);
});

test('half floats round trip within half an ulp', () => {
  for (const v of [0, 1, -1, 0.1, 3.14159, 1e-5, 65504, -0.0003]) {
    const h = fromHalf(toHalf(v));
    assert.ok(Math.abs(h - v) <= Math.abs(v) * 2 ** -11 + 2 ** -25, `${v} → ${h}`);
  }
});

test('the closed-form step-back is the spec loop', () => {
  for (let s = 1; s <= 24; s++) {
    for (let i = 0; i <= s + 2; i++) {
      for (let j = 0; j <= s + 2; j++) {
        let a = Math.min(i, s - 1);
        let b = Math.min(j, s - 1);
        while (a + b > s - 1) {
          if (a >= b) a--;
          else b--;
        }
        assert.deepEqual(stepBack(s, i, j), [a, b], `s ${s}, tap (${i}, ${j})`);
      }
    }
  }
});

test('every fixture decodes, whole and split into 7-byte pieces', async () => {
  for (const name of ['tetra-edge-v1.0.lfm', 'tetra-edge-v1.1.lfm', 'tetra-edge-v2.0.lfm', 'tetra-edge-v2.1.lfm', 'tetra-gap-v2.0.lfm', 'tetra-vertex-v2.0.lfm', 'strip-pages-v2.0.lfm']) {
    const bytes = fixture(name);
    const a = await decodeAll(bytes);
    const b = await decodeAll(bytes, 7);
    assert.ok(a.d.done, name);
    assert.deepEqual(a.terms, Array.from({ length: a.header.terms }, (_, i) => i + 1), name);
    assert.deepEqual(b.terms, a.terms, name);
    assert.deepEqual(b.gpu.dump(), a.gpu.dump(), name);
  }
});

// The spec's *Worked example*, evaluated from what the textures hold, with
// the taps the shader computes: surface taps stepped back onto the lattice
// and read from the slot's patch, view taps read from the element's strip
// through the row table; then each map's scale and bias from the records,
// as the shader applies them.
function evalPixel(m, t, b, eye) {
  const { geometry: g, layout, gpu } = m;
  const cls = g.triClass[t];
  const s = g.classes[cls];
  const L = layout.groups[cls];
  const R = g.viewRes;
  const V = layout.view;
  const CV = layout.chromaView;
  const x = Math.min(Math.max(b[1] * s - 0.5, 0), s - 1);
  const y = Math.min(Math.max(b[2] * s - 0.5, 0), s - 1);
  const i0 = Math.floor(x);
  const j0 = Math.floor(y);
  const f = x - i0;
  const gg = y - j0;
  const taps = [[i0, j0, (1 - f) * (1 - gg)], [i0 + 1, j0, f * (1 - gg)], [i0, j0 + 1, (1 - f) * gg], [i0 + 1, j0 + 1, f * gg]];
  const corners = [0, 1, 2].map((k) => g.triangles[3 * t + k]);
  const sum = [0, 0, 0];
  const seen = [];
  for (let slot = 0; slot < 3; slot++) {
    const e = g.triElements[3 * t + slot];
    if (e === 0xffffffff || seen.includes(e)) continue;
    seen.push(e);
    const el = g.elements[e];
    let vx = 0;
    let vy = 0;
    corners.forEach((v, a) => {
      const d = [0, 1, 2].map((i) => eye[i] - g.positions[3 * v + i]);
      const len = Math.hypot(...d);
      const u = d.map((q) => q / len);
      vx += b[a] * (u[0] * el.x[0] + u[1] * el.x[1] + u[2] * el.x[2] + 1) / 2;
      vy += b[a] * (u[0] * el.y[0] + u[1] * el.y[1] + u[2] * el.y[2] + 1) / 2;
    });
    const u = Math.min(Math.max(vx * R - 0.5, 0), R - 1);
    const v = Math.min(Math.max(vy * R - 0.5, 0), R - 1);
    const u0 = Math.floor(u);
    const v0 = Math.floor(v);
    const u1 = Math.min(u0 + 1, R - 1);
    const v1 = Math.min(v0 + 1, R - 1);
    const al = u - u0;
    const be = v - v0;
    const cells = [[u0, v0, (1 - al) * (1 - be)], [u1, v0, al * (1 - be)], [u0, v1, (1 - al) * be], [u1, v1, al * be]];
    const cell = layout.elementData.subarray(12 * e + 8, 12 * e + 11);
    const rank = g.groups[cls].triangles.indexOf(t);
    const [p, px, py, turned] = patchOf({ s, cols: L.cols, rows: L.rows }, 3 * rank + slot);
    for (let n = 0; n < layout.slots; n++) {
      const rec = gpu.records[n];
      if (!rec) continue;
      const ri = 3 * t + slot;
      const sy = rec.surfaceY.subarray(2 * ri, 2 * ri + 2);
      const sc = rec.surfaceC ? rec.surfaceC.subarray(4 * ri, 4 * ri + 4) : [0, 0, 0, 0];
      const vy = rec.viewY.subarray(2 * e, 2 * e + 2);
      const vc = rec.viewC ? rec.viewC.subarray(8 * e, 8 * e + 5) : [-1, 0, 0, 0, 0];
      const sScale = [sy[0], sc[0], sc[2]];
      const sBias = [sy[1], sc[1], sc[3]];
      const vScale = [vy[0], vc[1], vc[3]];
      const vBias = [vy[1], vc[2], vc[4]];
      const Y = gpu.surfY[cls].get(p * layout.slots + n);
      const C = rec.chromaSlot >= 0 ? gpu.surfC[cls].get(`${p}:${rec.chromaSlot}`) : null;
      const VY = gpu.viewY.get(cell[2] * layout.slots + n);
      const q = vc[0];
      const perPage = CV.cols * CV.rows;
      const VC = q >= 0 ? gpu.viewC.get(Math.floor(q / perPage)) : null;
      const cx = ((q % perPage) % CV.cols) * R;
      const cy = Math.floor((q % perPage) / CV.cols) * V.strip;
      for (let c = 0; c < 3; c++) {
        let S = 0;
        for (const [i, j, w] of taps) {
          const [x, y] = patchTexel(s, px, py, turned, ...stepBack(s, i, j));
          const at = y * L.width + x;
          const byte = c === 0 ? Y[at] : C ? C[2 * at + c - 1] : 0;
          S += (w * byte) / 255;
        }
        let Vv = 0;
        for (const [cu, cv, w] of cells) {
          const [du, dv] = stripPlace(V, R, cu, cv);
          const byte = c === 0 ? VY[(cell[1] + dv) * V.width + cell[0] + du] : VC ? VC[2 * ((cy + dv) * CV.cols * R + cx + du) + c - 1] : 0;
          Vv += (w * byte) / 255;
        }
        sum[c] += (sScale[c] * S + sBias[c]) * (vScale[c] * Vv + vBias[c]);
      }
    }
  }
  return sum;
}

test('the spec worked example comes out of the texture layout', async () => {
  const m = await decodeAll(fixture('tetra-edge-v1.1.lfm'));
  const sum = evalPixel(m, 1, [0.1, 0.45, 0.45], [0.5, -2, 0]);
  const want = [0.4094, -0.1903, -0.5802];
  sum.forEach((v, c) => assert.ok(Math.abs(v - want[c]) < 2e-3, `channel ${c}: ${v} vs ${want[c]}`));
  const r = sum[0] + 1.402 * sum[1];
  const bl = sum[0] + 1.772 * sum[2];
  const gr = (sum[0] - 0.299 * r - 0.114 * bl) / 0.587;
  const srgb = (v) => Math.round(255 * (v <= 0.0031308 ? 12.92 * v : 1.055 * v ** (1 / 2.4) - 0.055));
  // Within one 8-bit step of the spec's (105, 224, 0).
  [r, gr, bl].map((v) => srgb(Math.min(Math.max(v, 0), 1))).forEach((v, c) => assert.ok(Math.abs(v - [105, 224, 0][c]) <= 1, `sRGB ${c}: ${v}`));
});

test('a flipped bit is reported by chunk, after the terms before it', async () => {
  const bytes = fixture('tetra-edge-v2.1.lfm').slice();
  const d = new PushDecoder();
  const toc = (() => {
    const h = parseHeader(bytes);
    d.push(bytes.subarray(0, h.bodyStart));
    return d.toc;
  })();
  const e = toc.find((x) => x.kind === KIND.term && x.term === 2 && x.stored > 40);
  bytes[e.offset + Math.floor(e.stored / 2)] ^= 1;
  const s = new DecodeSession(d.header, { maxTextureSize: 4096, maxLayers: 256 });
  const terms = [];
  let error = null;
  for (const ev of d.push(bytes.subarray(d.header.bodyStart))) {
    try {
      for (const msg of await s.chunk(ev.entry, ev.stored)) if (msg.type === 'term') terms.push(msg.term);
    } catch (err) {
      error = err;
      break;
    }
  }
  assert.deepEqual(terms, [1]);
  assert.match(error.message, new RegExp(`term 2 group ${e.group} chunk: checksum mismatch`));
});

test('the loader reads the head, the geometry and one range per term', async () => {
  const bytes = fixture('tetra-edge-v2.1.lfm');
  const src = new MemorySource(bytes, 'mem-a');
  const kinds = [];
  const loader = new Loader(src, { on: { chunk: (e) => kinds.push(e.kind) } });
  await loader.run();
  const h = parseHeader(bytes);
  // The head (16 KiB covers this small file whole) leaves nothing to read.
  assert.equal(src.requests, 1);
  assert.equal(kinds.length, h.chunks);
  // A file bigger than the head: strip-pages. Head, geometry (+ coarse), then per term.
  const big = fixture('strip-pages-v2.0.lfm');
  const src2 = new MemorySource(big, 'mem-b');
  const terms = new Set();
  const loader2 = new Loader(src2, { on: { chunk: (e) => e.kind === KIND.term && terms.add(e.term) } });
  await loader2.run();
  const hb = parseHeader(big);
  assert.equal(terms.size, hb.terms);
  assert.ok(src2.requests <= 2 + hb.terms, `${src2.requests} requests`);
  // Stopping at K terms fetches no more.
  const src3 = new MemorySource(big, 'mem-c');
  const loader3 = new Loader(src3, { terms: 1 });
  await loader3.run();
  assert.ok(loader3.decoder.offset < big.length);
});

test('a changed ETag restarts from the head once, then fails', async () => {
  const bytes = fixture('strip-pages-v2.0.lfm');
  let etag = '"a"';
  let calls = 0;
  const fetchImpl = async (url, opts) => {
    calls++;
    const m = /bytes=(\d+)-(\d+)/.exec(opts.headers.Range);
    const a = Number(m[1]);
    const b = Math.min(Number(m[2]) + 1, bytes.length);
    // The second request sees a new version of the file.
    if (calls === 2) etag = '"b"';
    return new Response(bytes.slice(a, b), { status: 206, headers: { ETag: etag, 'Content-Range': `bytes ${a}-${b - 1}/${bytes.length}` } });
  };
  const src = new FetchSource('http://x/a.lfm', { fetchImpl });
  const restarts = [];
  const loader = new Loader(src, { on: { restart: (why) => restarts.push(why) } });
  await loader.run();
  assert.equal(restarts.length, 1);
  assert.ok(loader.decoder.done);
  // A second change fails the load instead of looping.
  let n = 0;
  const flaky = async (url, opts) => {
    n++;
    const m = /bytes=(\d+)-(\d+)/.exec(opts.headers.Range);
    return new Response(bytes.slice(Number(m[1]), Number(m[2]) + 1), { status: 206, headers: { ETag: `"${n}"` } });
  };
  const l2 = new Loader(new FetchSource('http://x/b.lfm', { fetchImpl: flaky }));
  await assert.rejects(l2.run(), /changed/);
});

// A range host over `bytes`, counting requests; `fail(n)` makes request n throw.
function rangeHost(bytes, fail = () => false) {
  const host = { calls: 0 };
  host.fetch = async (url, opts) => {
    host.calls++;
    if (fail(host.calls)) throw new TypeError('connection reset');
    const m = /bytes=(\d+)-(\d+)/.exec(opts.headers.Range);
    const a = Number(m[1]);
    const b = Math.min(Number(m[2]) + 1, bytes.length);
    return new Response(bytes.slice(a, b), { status: 206, headers: { ETag: '"same"', 'Content-Range': `bytes ${a}-${b - 1}/${bytes.length}` } });
  };
  return host;
}

test('a failed range is retried from the last complete chunk', async () => {
  const bytes = fixture('strip-pages-v2.0.lfm');
  const host = rangeHost(bytes, (n) => n === 2);
  const seen = [];
  const notes = [];
  const loader = new Loader(new FetchSource('http://x/c.lfm', { fetchImpl: host.fetch }), {
    on: { chunk: (e) => seen.push(e.index), note: (t) => notes.push(t) },
  });
  await loader.run();
  assert.ok(loader.decoder.done);
  assert.deepEqual(seen, Array.from({ length: parseHeader(bytes).chunks }, (_, i) => i));
  assert.equal(notes.length, 1);
  assert.match(notes[0], /connection reset; retrying from byte \d+/);
});

test('a stream cut mid-chunk is resumed by a range from the last complete chunk', async () => {
  const bytes = fixture('strip-pages-v2.0.lfm');
  const cut = Math.floor(bytes.length * 0.6);
  const saved = globalThis.fetch;
  globalThis.fetch = async () => {
    let sent = false;
    const body = new ReadableStream({
      pull(ctl) {
        if (!sent) {
          sent = true;
          ctl.enqueue(bytes.slice(0, cut));
        } else {
          ctl.error(new TypeError('network error'));
        }
      },
    });
    return new Response(body, { status: 200, headers: { ETag: '"same"' } });
  };
  try {
    const host = rangeHost(bytes);
    const seen = [];
    const notes = [];
    const loader = new Loader(new FetchSource('http://x/d.lfm', { fetchImpl: host.fetch }), {
      stream: 'http://x/api/archives/d/stream',
      on: { chunk: (e) => seen.push(e.index), note: (t) => notes.push(t) },
    });
    await loader.run();
    assert.ok(loader.decoder.done);
    // Every chunk exactly once, in order: the partial one was dropped and fetched again.
    assert.deepEqual(seen, Array.from({ length: parseHeader(bytes).chunks }, (_, i) => i));
    assert.ok(host.calls >= 1);
    assert.match(notes.join('\n'), new RegExp(`stream cut at byte ${cut}.*resuming by range from byte \\d+`));
  } finally {
    globalThis.fetch = saved;
  }
});

// Term numbers are global: in the gap fixture element 2 has luma terms 1
// and 3 (not 2) and Cr term 2 (not 1); the maps it has sit in the slots of
// their term numbers and the skipped slots stay zero, so the slot arrays
// equal those of the fixture without the gap except at those maps.
test('a channel that skips a term leaves that term slot at zero', async () => {
  const gap = await decodeAll(fixture('tetra-gap-v2.0.lfm'));
  const full = await decodeAll(fixture('tetra-edge-v2.0.lfm'));
  assert.deepEqual(gap.terms, [1, 2, 3]);
  const { layout, geometry: g } = gap;
  const V = layout.view;
  const CV = layout.chromaView;
  const R = g.viewRes;
  // Element 2's view map value in `slot`, channel c, cell (u, v): scale · byte / 255 + bias.
  const value = (m, slot, c, u0, v0) => {
    const cell = m.layout.elementData.subarray(12 * 2 + 8, 12 * 2 + 11);
    const rec = m.gpu.records[slot];
    const y = rec.viewY.subarray(4, 6);
    const r = rec.viewC ? rec.viewC.subarray(16, 21) : [-1];
    const [u, v] = stripPlace(V, R, u0, v0);
    if (c === 0) return y[0] * m.gpu.viewY.get(cell[2] * m.layout.slots + slot)[(cell[1] + v) * V.width + cell[0] + u] / 255 + y[1];
    if (r[0] < 0) return 0;
    const q = r[0];
    const page = m.gpu.viewC.get(Math.floor(q / (CV.cols * CV.rows)));
    const k = q % (CV.cols * CV.rows);
    const byte = page[2 * ((Math.floor(k / CV.cols) * V.strip + v) * CV.cols * R + (k % CV.cols) * R + u) + c - 1];
    return c === 1 ? r[1] * byte / 255 + r[2] : r[3] * byte / 255 + r[4];
  };
  for (let v = 0; v < R; v++) {
    for (let u = 0; u < R; u++) {
      assert.equal(value(gap, 1, 0, u, v), 0, 'luma term 2 skipped');
      assert.equal(value(gap, 0, 1, u, v), 0, 'Cr term 1 skipped');
      assert.equal(value(gap, 2, 0, u, v), value(full, 2, 0, u, v), 'luma term 3 in slot 2');
      assert.equal(value(gap, 1, 1, u, v), value(full, 1, 1, u, v), 'Cr term 2 in slot 1');
    }
  }
});

test('a 206 with another range than the one asked for is refused', async () => {
  assert.deepEqual(parseContentRange('bytes 10-19/100'), { start: 10, end: 19, total: 100 });
  assert.deepEqual(parseContentRange('bytes 0-0/*'), { start: 0, end: 0, total: null });
  assert.equal(parseContentRange(null), null);
  const bytes = fixture('tetra-edge-v2.0.lfm');
  // A cache that always answers from byte 0.
  const wrong = async (url, opts) => {
    const m = /bytes=(\d+)-(\d+)/.exec(opts.headers.Range);
    const n = Number(m[2]) - Number(m[1]) + 1;
    return new Response(bytes.slice(0, n), { status: 206, headers: { 'Content-Range': `bytes 0-${n - 1}/${bytes.length}` } });
  };
  const src = new FetchSource('http://x/a.lfm', { fetchImpl: wrong });
  await assert.rejects(src.getBytes(100, 50), /asked for bytes 100-149, the host answered bytes 0-49/);
  // From byte 0 it is the range asked for.
  const got = await src.getBytes(0, 50);
  assert.equal(got.data.length, 50);
});

test('textures beyond the device limits are named, not drawn black', async () => {
  const m = await decodeAll(fixture('tetra-edge-v2.0.lfm'));
  const roomy = { maxTextureSize: 16384, maxLayers: 2048 };
  checkLimits(m.layout, roomy);
  // 100,000 elements need 293 rows of element records.
  const many = { ...m.layout, elements: 100000 };
  assert.throws(() => checkLimits(many, { ...roomy, maxTextureSize: 256 }), /the element records is 1024 × 293 texels/);
  assert.throws(() => checkLimits(m.layout, { ...roomy, maxLayers: 1 }), /needs \d+ layers \(the limit is 1\)/);
});

// The archives tests/crafted.rs makes from tetra-edge-v2.1 (chunks out of
// order or apart, flags in a newer minor, two zstd frames, a stored chunk,
// unknown kinds and codecs, a coarse chunk in a 2.0 file), handed over by
// tests/web.rs in LFM_CRAFTED_DIR: the valid ones decode to the base
// fixture's slot arrays, the others are refused with a FormatError.
test('crafted archives are read or refused as the native reader does', async (t) => {
  const dir = process.env.LFM_CRAFTED_DIR;
  if (!dir) return t.skip('LFM_CRAFTED_DIR not set (tests/web.rs sets it)');
  const list = JSON.parse(readFileSync(join(dir, 'list.json'), 'utf8'));
  assert.ok(list.length >= 7);
  const base = await decodeAll(fixture('tetra-edge-v2.1.lfm'));
  for (const [name, valid] of list) {
    const bytes = new Uint8Array(readFileSync(join(dir, `${name}.lfm`)));
    let m = null;
    let error = null;
    try {
      m = await decodeAll(bytes);
    } catch (err) {
      error = err;
    }
    if (valid) {
      assert.equal(error, null, `${name}: ${error}`);
      assert.deepEqual(m.terms, [1, 2, 3], name);
      assert.deepEqual(m.gpu.dump(), base.gpu.dump(), name);
    } else {
      assert.ok(error && error.name === 'FormatError', `${name}: ${error}`);
    }
  }
});
