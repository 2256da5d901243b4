// One archive in one canvas: the loader fetches, a pooled worker decodes,
// the frame loop uploads what has arrived (one term per frame at most) and
// draws when something changed. The page (main.js) and the element
// (lfm-viewer.js) are each a Viewer with their own heads-up display.

import { Gate, Loader } from './archive.js';
import { Renderer } from './renderer.js';
import { Orbit } from './controls.js';
import { pool } from './pool.js';
import { nativeZstd } from './session.js';

export function fmtBytes(n) {
  if (n === null || n === undefined) return '?';
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} KiB`;
  return `${(n / 1048576).toFixed(2)} MiB`;
}

export class Viewer {
  /**
   * `source`: a byte source (source.js); options: `stream` (lfm-serve's
   * stream URL), `terms` (a cap), `background` ([r, g, b] in 0–1), `up` and
   * `orbit` (controls.js overrides), `autoRotate` (radians per second),
   * `worker` (false: decode on this thread), `keys` (the element that takes
   * the orbit's keys), `wheel` (whether a wheel event zooms), `visible` (false: read the head only, until
   * setVisible(true)), `size` ([w, h] fixed), `on` { change(state), load(state),
   * error(message), drawn(state), manifest(manifest) }.
   */
  constructor(canvas, source, opts = {}) {
    this.canvas = canvas;
    this.opts = opts;
    this.on = opts.on || {};
    this.maxTerms = opts.terms > 0 ? opts.terms : Infinity;
    this.renderer = new Renderer(canvas);
    if (opts.background) this.renderer.background = opts.background;
    this.fixedCamera = null;
    this.fixedSize = opts.size || null;
    this.dirty = true;
    this.uploads = [];
    this.running = true;
    this.orbit = new Orbit(canvas, () => {
      this.fixedCamera = null;
      this.dirty = true;
    }, { keys: opts.keys || window, up: opts.up, orbit: opts.orbit, autoRotate: opts.autoRotate, wheel: opts.wheel });
    // The state the HUD shows and tests read.
    this.s = {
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
      visible: opts.visible !== false,
      error: null,
      notes: [],
      frames: 0,
      fps: 0, // what the last frame's cost allows: 1000 / drawMs
      drawMs: 0,
      drawnPerSecond: 0,
      gpuBytes: this.renderer.bytes,
      gpuTermBytes: [], // what each term's maps occupy of it
      decoder: nativeZstd() ? 'DecompressionStream(zstd)' : 'fzstd 0.1.1',
      decoding: '',
    };
    this.gate = new Gate(this.s.visible);
    this.decoding = pool().open((m) => this.onMessage(m), { worker: opts.worker !== false });
    this.s.decoding = this.decoding.where;
    this.loader = new Loader(source, {
      stream: opts.stream || null,
      terms: this.maxTerms,
      gate: this.gate,
      on: {
        header: (h) => {
          this.s.declaredTerms = h.terms;
          this.s.total = h.fileLength;
          this.decoding.begin(h, this.renderer.limits);
        },
        chunk: (entry, stored) => this.decoding.chunk(entry, stored),
        progress: (bytes, total) => {
          this.s.bytes = bytes;
          this.s.total = total;
          this.on.change?.(this.s);
        },
        note: (text) => this.s.notes.push(text),
        restart: (why) => {
          this.s.notes.push(`${why}: restarting from the head`);
          this.renderer.clear();
          this.uploads.length = 0;
          this.s.termsArrived = 0;
          this.s.termsShown = 0;
          this.s.coarse = false;
        },
      },
    });
    this.s.phase = 'loading';
    this.loader.run().then(() => {
      this.s.fetched = true;
      this.settle();
    }).catch((err) => {
      if (err.name !== 'AbortError') this.fail(err.message);
    });
    this.onePixel = new Uint8Array(4);
    this.fpsFrames = 0;
    this.fpsStart = performance.now();
    const loop = (now) => {
      if (!this.running) return;
      this.frame(now);
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  onMessage(msg) {
    const s = this.s;
    if (msg.type === 'manifest') {
      // Upright, at the capture's default view, once the geometry is here.
      this.orbit.setManifest(msg.manifest);
      this.on.manifest?.(msg.manifest);
    } else if (msg.type === 'geometry') {
      this.renderer.setGeometry(msg.layout);
      this.orbit.setBounds(msg.layout.bounds);
      s.gpuBytes = this.renderer.bytes;
      if (s.phase === 'loading') s.phase = 'geometry';
      this.dirty = true;
    } else if (msg.type === 'coarse') {
      this.renderer.setCoarse(msg.groups);
      s.coarse = true;
      this.dirty = true;
    } else if (msg.type === 'term') {
      this.uploads.push(msg);
    } else if (msg.type === 'note') {
      s.notes.push(msg.note);
    } else if (msg.type === 'error') {
      this.fail(msg.message);
    }
  }

  /** Loaded once the fetch is over and every term it brought is on the GPU. */
  settle() {
    const s = this.s;
    const want = Math.min(s.declaredTerms, this.maxTerms);
    if (!s.error && s.fetched && s.termsArrived >= want && this.uploads.length === 0 && s.phase !== 'loaded') {
      s.phase = 'loaded';
      this.on.load?.(s);
    }
  }

  fail(message) {
    if (this.s.error) return;
    this.s.error = message;
    this.s.phase = 'error';
    this.loader.stop();
    this.dirty = true;
    this.on.error?.(message);
  }

  /** In view or not: out of view it neither fetches past the head nor draws. */
  setVisible(v) {
    this.s.visible = v;
    this.gate.set(v);
    if (v) this.dirty = true;
  }

  state() {
    return { ...this.s, notes: [...this.s.notes] };
  }

  setCamera(cam) {
    this.fixedCamera = cam;
    this.fixedSize = [cam.width, cam.height];
    this.dirty = true;
  }

  setTerms(k) {
    this.s.termsWanted = k;
    this.dirty = true;
  }

  /** Back to the orbit (after setCamera), at the size option's or the canvas's. */
  freeCamera() {
    this.fixedCamera = null;
    this.fixedSize = this.opts.size || null;
    if (!this.fixedSize) {
      this.canvas.style.width = '';
      this.canvas.style.height = '';
    }
    this.dirty = true;
  }

  /** Draws now on `background` and returns the canvas's RGBA rows, top first; then draws as before. */
  rgba(background = null) {
    const keep = this.renderer.background;
    if (background) this.renderer.background = background;
    this.frame(performance.now(), true);
    const px = this.renderer.pixels();
    this.renderer.background = keep;
    this.dirty = true;
    return px;
  }

  /** Draws now and returns the canvas as base64 RGBA rows, top first. */
  pixels() {
    this.frame(performance.now(), true);
    const px = this.renderer.pixels();
    let b = '';
    for (let i = 0; i < px.length; i += 0x8000) b += String.fromCharCode.apply(null, px.subarray(i, i + 0x8000));
    return { width: this.canvas.width, height: this.canvas.height, rgba: btoa(b), terms: this.s.termsShown };
  }

  frame(now, force = false) {
    const s = this.s;
    const canvas = this.canvas;
    // One completed term's uploads per frame, between draws (in view or not:
    // what was fetched is on the GPU when it comes back into view).
    const u = this.uploads.shift();
    if (u) {
      this.renderer.upload(u.term, u.uploads, u.info);
      s.termsArrived = u.term;
      s.gpuBytes = this.renderer.bytes;
      s.gpuTermBytes = [...this.renderer.termBytes];
      this.dirty = true;
      this.settle();
      this.on.change?.(s);
    }
    if (!s.visible && !force) return;
    // Size: the camera's, the size option's, or the canvas's on the page.
    const [w, h] = this.fixedSize || [Math.round(canvas.clientWidth * devicePixelRatio), Math.round(canvas.clientHeight * devicePixelRatio)];
    if (this.fixedSize) {
      canvas.style.width = `${w}px`;
      canvas.style.height = `${h}px`;
    }
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = Math.max(w, 1);
      canvas.height = Math.max(h, 1);
      this.dirty = true;
    }
    if (!this.fixedCamera && this.orbit.spin(now)) this.dirty = true;
    if (this.dirty || force) {
      const k = s.termsWanted === null ? s.termsArrived : Math.min(s.termsWanted, s.termsArrived);
      const cam = this.fixedCamera || this.orbit.camera(canvas.width, canvas.height);
      // The frame's cost, to the end of its GPU work (the HUD's fps is
      // what the renderer could sustain; frames are drawn only on change).
      const t0 = performance.now();
      this.renderer.draw(cam, k);
      // gl.finish returns before Chromium's GPU process is done; a 1-pixel
      // read waits for it.
      const gl = this.renderer.gl;
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, this.onePixel);
      s.drawMs = performance.now() - t0;
      if (k > s.termsShown && s.bytesAtTerm[k - 1] === undefined) {
        for (let t = s.bytesAtTerm.length; t < k; t++) s.bytesAtTerm[t] = s.bytes;
      }
      s.termsShown = k;
      s.frames++;
      this.fpsFrames++;
      this.dirty = false;
      this.on.drawn?.(s);
    }
    if (now - this.fpsStart > 1000) {
      // Frames actually drawn in the last second (while orbiting, say).
      s.drawnPerSecond = (this.fpsFrames * 1000) / (now - this.fpsStart);
      this.fpsFrames = 0;
      this.fpsStart = now;
    }
    s.fps = s.drawMs > 0 ? 1000 / s.drawMs : 0;
    this.on.change?.(s);
  }

  /** Stops fetching and drawing, and gives back the GPU and worker session. */
  destroy() {
    this.running = false;
    this.loader.stop();
    this.decoding.close();
    this.orbit.detach();
    this.renderer.destroy();
  }
}
