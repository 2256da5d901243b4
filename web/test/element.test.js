// Unit tests of what the embeddable element rests on, under `node --test`:
// a closed gate keeps the loader at the head (an element out of view), the
// stream route's URL maps to its file route, camera-orbit and up parse as
// documented.

import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { dirname, join } from 'node:path';
import { KIND, parseHeader } from '../decoder.js';
import { Gate, HEAD_BYTES, Loader } from '../archive.js';
import { MemorySource } from '../source.js';
import { archiveSources } from '../routes.js';
import { parseOrbit, parseUp } from '../controls.js';
import { nearestCamera, parseTransforms, psnr } from '../compare.js';

const here = dirname(fileURLToPath(import.meta.url));
const fixture = (name) => new Uint8Array(readFileSync(join(here, '../../format-spec/fixtures', name)));
const tick = () => new Promise((r) => setTimeout(r, 20));

test('a closed gate holds the loader at the head until it opens', async () => {
  const bytes = fixture('strip-pages-v2.0.lfm');
  const h = parseHeader(bytes);
  assert.ok(bytes.length > HEAD_BYTES, 'the fixture must be bigger than the head');
  const src = new MemorySource(bytes, 'gate-a');
  const gate = new Gate(false);
  const kinds = [];
  const loader = new Loader(src, { gate, on: { chunk: (e) => kinds.push(e.kind) } });
  let done = false;
  const run = loader.run().then(() => {
    done = true;
  });
  for (let i = 0; i < 5; i++) await tick();
  assert.equal(done, false);
  assert.equal(src.requests, 1, 'only the head is read while closed');
  assert.ok(loader.decoder.offset <= HEAD_BYTES);
  assert.ok(kinds.includes(KIND.manifest));
  // Chunks that lie inside the head's prefetch are decoded; none past it.
  const inHead = loader.decoder.toc.filter((e) => e.end <= HEAD_BYTES).length;
  assert.equal(kinds.length, inHead, `${kinds}`);
  assert.ok(inHead < h.chunks);
  gate.set(true);
  await run;
  assert.equal(kinds.length, h.chunks);
  // Stopping a waiting loader ends its run with an AbortError.
  const held = new Loader(new MemorySource(bytes, 'gate-b'), { gate: new Gate(false) });
  const p = held.run();
  await tick();
  held.stop();
  await assert.rejects(p, { name: 'AbortError' });
});

test("lfm-serve's stream route is read as a stream, resumed from its file route", () => {
  const base = 'http://127.0.0.1:8080/examples/embed.html';
  assert.deepEqual(archiveSources('../api/archives/demo/stream?rate=100', base), {
    file: 'http://127.0.0.1:8080/archives/demo.lfm',
    stream: 'http://127.0.0.1:8080/api/archives/demo/stream?rate=100',
  });
  assert.deepEqual(archiveSources('/pre/fix/api/archives/a%20b/stream', base), {
    file: 'http://127.0.0.1:8080/pre/fix/archives/a%20b.lfm',
    stream: 'http://127.0.0.1:8080/pre/fix/api/archives/a%20b/stream',
  });
  for (const src of ['https://cdn.example/x/teapot.lfm', '../archives/demo.lfm', '/api/archives//stream', '/api/archives/a/b/stream']) {
    assert.equal(archiveSources(src, base).stream, null, src);
  }
});

test('camera-orbit and up parse as model-viewer writes them', () => {
  const deg = Math.PI / 180;
  const o = parseOrbit('40deg 75deg 120%');
  assert.ok(Math.abs(o.yaw - 40 * deg) < 1e-12 && Math.abs(o.polar - 75 * deg) < 1e-12);
  assert.equal(o.distanceScale, 1.2);
  assert.equal(o.distance, null);
  assert.deepEqual(parseOrbit('auto auto 3m'), { yaw: null, polar: null, distance: 3, distanceScale: null });
  assert.equal(parseOrbit('1rad').yaw, 1);
  assert.equal(parseOrbit('15').yaw, 15 * deg);
  for (const bad of ['sideways', '1 2 3 4', '10deg 20deg far']) assert.equal(parseOrbit(bad), null, bad);
  assert.deepEqual(parseUp('-z'), [0, 0, -1]);
  assert.deepEqual(parseUp('+y'), [0, 1, 0]);
  assert.deepEqual(parseUp('0 0 2'), [0, 0, 1]);
  assert.deepEqual(parseUp('0, 3, 4'), [0, 0.6, 0.8]);
  for (const bad of ['up', '0 0 0', '1 2']) assert.equal(parseUp(bad), null, bad);
});

test('capture cameras read as the native reader reads them; the nearest one and the PSNR rule', () => {
  // A camera at (0, 0, 5) looking down −z with +y up (OpenGL axes): ours
  // looks along +z_cam = −z world, +y_cam = −y world.
  const json = { camera_angle_x: Math.PI / 2, w: 64, h: 48, frames: [
    { file_path: 'train/a', transform_matrix: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 5], [0, 0, 0, 1]] },
    { file_path: 'train/b.jpg', fl_x: 40, transform_matrix: [[0, 0, 1, 5], [0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1]] },
  ] };
  const cams = parseTransforms(json, 'http://h/cap/transforms_train.json', 'train');
  assert.equal(cams.length, 2);
  const [a, b] = cams;
  assert.equal(a.name, 'a');
  assert.equal(a.photo, 'http://h/cap/train/a.png');
  assert.equal(b.photo, 'http://h/cap/train/b.jpg');
  assert.ok(Math.abs(a.fx - 32) < 1e-9 && a.fy === a.fx && a.cx === 32 && a.cy === 24);
  assert.equal(b.fx, 40);
  assert.deepEqual(a.rotation, [1, 0, 0, -0, -1, -0, -0, -0, -1]);
  assert.deepEqual(a.translation, [-0, 0, 5]);
  // The world origin projects to the principal point: R·0 + t = (0, 0, 5).
  assert.deepEqual(nearestCamera(cams, [0, 0.1, 3], [0, 0, 0]), 0);
  assert.deepEqual(nearestCamera(cams, [2, 0, 0.1], [0, 0, 0]), 1);
  // PSNR over opaque pixels only: one pixel off by 255 is skipped where transparent.
  const photo = new Uint8Array([10, 20, 30, 255, 0, 0, 0, 0]);
  const got = new Uint8Array([10, 20, 30, 255, 255, 255, 255, 255]);
  assert.equal(psnr(got, photo, true), Infinity);
  assert.ok(Math.abs(psnr(got, photo, false) - -10 * Math.log10(0.5)) < 1e-9);
});
