// The page: the archive list, or the viewer for `?archive=NAME` (lfm-serve)
// or `?url=URL` (any host that serves byte ranges). Fetching runs in the
// loader, decoding in a worker; the render loop only uploads what has
// arrived (one term per frame at most) and draws when something changed.
//
// Parameters: archive, url, stream=1 (lfm-serve's stream route), rate=B
// (bytes/s, with stream), terms=K (stop after K terms), bg=RRGGBB, size=WxH.

import { Loader } from './archive.js';
import { FetchSource, FileSource } from './source.js';
import { Renderer } from './renderer.js';
import { Orbit } from './controls.js';
import { route } from './routes.js';
import { DecodeSession, nativeZstd } from './session.js';

const params = new URLSearchParams(location.search);
const $ = (id) => document.getElementById(id);

function fmtBytes(n) {
  if (n === null || n === undefined) return '?';
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} KiB`;
  return `${(n / 1048576).toFixed(2)} MiB`;
}

// The state the HUD shows and tests read (window.lfm.state()).
const state = {
  // idle → loading → geometry (decoded) → loaded (every term fetched and
  // uploaded), or error. Fetching usually ends before decoding does.
  phase: 'idle',
  fetched: false,
  bytes: 0,
  total: null,
  declaredTerms: 0,
  termsArrived: 0,
  termsShown: 0,
  termsWanted: null, // the slider; null follows what has arrived
  bytesAtTerm: [], // bytes received when each term was drawn first
  coarse: false,
  error: null,
  notes: [],
  frames: 0,
  fps: 0, // what the last frame's cost allows: 1000 / drawMs
  drawMs: 0,
  drawnPerSecond: 0,
  gpuBytes: 0,
  decoder: nativeZstd() ? 'DecompressionStream(zstd)' : 'fzstd 0.1.1',
};

function showList() {
  $('list').hidden = false;
  fetch(route('list')).then((r) => {
    if (!r.ok) throw new Error(`HTTP ${r.status}`);
    return r.json();
  }).then((j) => {
    const rows = $('rows');
    rows.textContent = '';
    if (!j.archives.length) rows.innerHTML = '<tr><td colspan="4">no archives in this folder yet</td></tr>';
    for (const a of j.archives) {
      const tr = document.createElement('tr');
      const link = document.createElement('a');
      link.href = `?archive=${encodeURIComponent(a.name)}`;
      link.textContent = a.name;
      const td = document.createElement('td');
      td.append(link);
      tr.append(td);
      for (const v of [fmtBytes(a.bytes), a.terms, a.triangles ?? '']) {
        const c = document.createElement('td');
        c.textContent = v;
        c.className = 'n';
        tr.append(c);
      }
      rows.append(tr);
    }
  }).catch((e) => {
    $('rows').innerHTML = '';
    const tr = document.createElement('tr');
    const td = document.createElement('td');
    td.colSpan = 4;
    td.textContent = `No archive list here (${e.message}): this is not lfm-serve. Open an archive with ?url=URL, or pick a local file.`;
    tr.append(td);
    $('rows').append(tr);
  });
  $('file').addEventListener('change', () => {
    const f = $('file').files[0];
    if (f) startViewer(new FileSource(f), null);
  });
}

function startViewer(source, streamUrl) {
  $('list').hidden = true;
  $('viewer').hidden = false;
  const canvas = $('canvas');
  const renderer = new Renderer(canvas);
  if (params.get('bg')) {
    const h = params.get('bg');
    renderer.background = [0, 2, 4].map((i) => parseInt(h.slice(i, i + 2), 16) / 255);
  }
  state.gpuBytes = renderer.bytes;
  let fixedCamera = null;
  let fixedSize = null;
  if (params.get('size')) {
    const [w, h] = params.get('size').split('x').map(Number);
    if (w > 0 && h > 0) fixedSize = [w, h];
  }
  let dirty = true;
  const orbit = new Orbit(canvas, () => {
    fixedCamera = null;
    dirty = true;
  });
  const uploads = []; // completed terms waiting for a frame
  let bounds = { centre: [0, 0, 0], radius: 1 };
  let generation = 0;

  // Decoding: a module worker, or this thread where workers cannot load modules.
  let worker = null;
  let session = null;
  const onMessage = (msg) => {
    if (msg.generation !== generation) return;
    if (msg.type === 'manifest') {
      // Upright, at the capture's default view, once the geometry is here.
      orbit.setManifest(msg.manifest);
    } else if (msg.type === 'geometry') {
      renderer.setGeometry(msg.layout);
      bounds = msg.layout.bounds;
      orbit.setBounds(bounds);
      state.gpuBytes = renderer.bytes;
      if (state.phase === 'loading') state.phase = 'geometry';
      dirty = true;
    } else if (msg.type === 'coarse') {
      renderer.setCoarse(msg.groups);
      state.coarse = true;
      dirty = true;
    } else if (msg.type === 'term') {
      uploads.push(msg);
    } else if (msg.type === 'note') {
      state.notes.push(msg.note);
    } else if (msg.type === 'error') {
      fail(msg.message);
    }
  };
  try {
    if (params.get('worker') !== '0') {
      worker = new Worker(new URL('./worker.js', import.meta.url), { type: 'module' });
      worker.onmessage = (ev) => onMessage(ev.data);
      worker.onerror = (ev) => {
        ev.preventDefault();
        fail(`the decoding worker failed: ${ev.message || 'could not load'}`);
      };
    }
  } catch {
    worker = null;
  }
  let queue = Promise.resolve();
  const begin = (header) => {
    generation++;
    const limits = renderer.limits;
    if (worker) worker.postMessage({ type: 'begin', generation, header, limits });
    else session = new DecodeSession(header, limits);
  };
  const sendChunk = (entry, stored) => {
    if (worker) {
      worker.postMessage({ type: 'chunk', generation, entry, stored }, [stored.buffer]);
      return;
    }
    const gen = generation;
    queue = queue.then(async () => {
      if (!session) return;
      try {
        for (const m of await session.chunk(entry, stored)) {
          m.generation = gen;
          onMessage(m);
        }
      } catch (err) {
        session = null;
        fail(err.message);
      }
    });
  };

  const maxTerms = Number(params.get('terms')) || Infinity;
  const loader = new Loader(source, {
    stream: streamUrl,
    terms: maxTerms,
    on: {
      header(h) {
        state.declaredTerms = h.terms;
        state.total = h.fileLength;
        begin(h);
      },
      chunk(entry, stored) {
        sendChunk(entry, stored);
      },
      progress(bytes, total) {
        state.bytes = bytes;
        state.total = total;
      },
      note(text) {
        state.notes.push(text);
      },
      restart(why) {
        state.notes.push(`${why}: restarting from the head`);
        renderer.clear();
        uploads.length = 0;
        state.termsArrived = 0;
        state.termsShown = 0;
        state.coarse = false;
      },
    },
  });
  // Loaded once the fetch is over and every term it brought is on the GPU.
  function settle() {
    const want = Math.min(state.declaredTerms, maxTerms);
    if (!state.error && state.fetched && state.termsArrived >= want && uploads.length === 0) state.phase = 'loaded';
  }
  function fail(message) {
    if (state.error) return;
    state.error = message;
    state.phase = 'error';
    loader.stop();
    dirty = true;
  }
  state.phase = 'loading';
  loader.run().then(() => {
    state.fetched = true;
    settle();
  }).catch((err) => {
    if (err.name !== 'AbortError') fail(err.message);
  });

  // Tests and scripts: read the state, fix the camera, read the pixels.
  window.lfm = {
    state: () => ({ ...state, notes: [...state.notes] }),
    setCamera(cam) {
      fixedCamera = cam;
      fixedSize = [cam.width, cam.height];
      dirty = true;
    },
    setTerms(k) {
      state.termsWanted = k;
      dirty = true;
    },
    // Draws now and returns the canvas as base64 RGBA rows, top first.
    pixels() {
      frame(performance.now(), true);
      const px = renderer.pixels();
      let s = '';
      for (let i = 0; i < px.length; i += 0x8000) s += String.fromCharCode.apply(null, px.subarray(i, i + 0x8000));
      return { width: canvas.width, height: canvas.height, rgba: btoa(s), terms: state.termsShown };
    },
  };

  const slider = $('terms');
  slider.addEventListener('input', () => {
    const v = Number(slider.value);
    state.termsWanted = v >= state.termsArrived ? null : v;
    dirty = true;
  });

  const onePixel = new Uint8Array(4);
  let fpsFrames = 0;
  let fpsStart = performance.now();
  function frame(now, force = false) {
    // Size: the camera's, the size parameter's, or the window's.
    const [w, h] = fixedSize || [Math.round(canvas.clientWidth * devicePixelRatio), Math.round(canvas.clientHeight * devicePixelRatio)];
    if (fixedSize) {
      canvas.style.width = `${w}px`;
      canvas.style.height = `${h}px`;
    }
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = Math.max(w, 1);
      canvas.height = Math.max(h, 1);
      dirty = true;
    }
    // One completed term's uploads per frame, between draws.
    const u = uploads.shift();
    if (u) {
      renderer.upload(u.term, u.uploads);
      state.termsArrived = u.term;
      state.gpuBytes = renderer.bytes;
      dirty = true;
      settle();
    }
    if (dirty || force) {
      const k = state.termsWanted === null ? state.termsArrived : Math.min(state.termsWanted, state.termsArrived);
      const cam = fixedCamera || orbit.camera(canvas.width, canvas.height);
      // The frame's cost, to the end of its GPU work (the HUD's fps is
      // what the renderer could sustain; frames are drawn only on change).
      const t0 = performance.now();
      renderer.draw(cam, k);
      // gl.finish returns before Chromium's GPU process is done; a 1-pixel
      // read waits for it.
      renderer.gl.readPixels(0, 0, 1, 1, renderer.gl.RGBA, renderer.gl.UNSIGNED_BYTE, onePixel);
      state.drawMs = performance.now() - t0;
      if (k > state.termsShown && state.bytesAtTerm[k - 1] === undefined) {
        for (let t = state.bytesAtTerm.length; t < k; t++) state.bytesAtTerm[t] = state.bytes;
      }
      state.termsShown = k;
      state.frames++;
      fpsFrames++;
      dirty = false;
    }
    if (now - fpsStart > 1000) {
      // Frames actually drawn in the last second (while orbiting, say).
      state.drawnPerSecond = (fpsFrames * 1000) / (now - fpsStart);
      fpsFrames = 0;
      fpsStart = now;
    }
    state.fps = state.drawMs > 0 ? 1000 / state.drawMs : 0;
    hud();
  }
  function loop(now) {
    frame(now);
    requestAnimationFrame(loop);
  }
  requestAnimationFrame(loop);

  let hudKey = '';
  function hud() {
    const key = [state.bytes, state.total, state.termsArrived, state.termsShown, state.error, state.notes.length, state.drawMs.toFixed(1), Math.round(state.drawnPerSecond), state.phase].join('|');
    if (key === hudKey) return;
    hudKey = key;
    const frac = state.total ? state.bytes / state.total : 0;
    $('bar').style.width = `${(100 * frac).toFixed(1)}%`;
    $('bytes').textContent = `${fmtBytes(state.bytes)} of ${fmtBytes(state.total)}`;
    $('termcount').textContent = `terms ${state.termsShown} shown · ${state.termsArrived} of ${state.declaredTerms} arrived${state.coarse && state.termsArrived === 0 ? ' · coarse level' : ''}`;
    $('fps').textContent = `frame ${state.drawMs.toFixed(1)} ms (${state.fps.toFixed(1)} fps) · drawn ${state.drawnPerSecond.toFixed(0)}/s · GPU ${fmtBytes(state.gpuBytes)}`;
    slider.max = String(Math.max(state.termsArrived, 1));
    slider.disabled = state.termsArrived < 1;
    slider.value = String(state.termsWanted === null ? state.termsArrived : state.termsWanted);
    const msg = $('message');
    if (state.error) {
      msg.textContent = `${state.error}${state.termsArrived ? ` — showing the ${state.termsArrived} term(s) decoded before it` : ''}`;
      msg.className = 'error';
    } else {
      msg.textContent = state.notes.length ? state.notes[state.notes.length - 1] : '';
      msg.className = '';
    }
  }
}

function main() {
  const name = params.get('archive');
  const url = params.get('url');
  if (name) {
    const stream = params.get('stream') === '1' ? `${route('stream', name)}${params.get('rate') ? `?rate=${encodeURIComponent(params.get('rate'))}` : ''}` : null;
    $('title').textContent = name;
    startViewer(new FetchSource(new URL(route('file', name), location.href).href), stream);
  } else if (url) {
    $('title').textContent = url;
    startViewer(new FetchSource(new URL(url, location.href).href), null);
  } else {
    showList();
  }
}

try {
  main();
} catch (err) {
  // No viewer (no WebGL2, say): say so on the page and to scripts.
  const m = $('message');
  m.textContent = err.message;
  m.className = 'error';
  $('viewer').hidden = false;
  state.error = err.message;
  state.phase = 'error';
  window.lfm = { state: () => ({ ...state }), setCamera() {}, setTerms() {}, pixels: () => null };
}
