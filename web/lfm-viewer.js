// <lfm-viewer src="…">: an lfm archive in any page, with one module import
// and no build step:
//
//   <script type="module" src="https://…/lfm-viewer.js"></script>
//   <lfm-viewer src="teapot.lfm" auto-rotate></lfm-viewer>
//
// Attributes: src (an archive URL, read by byte ranges, or lfm-serve's
// stream route `…/api/archives/NAME/stream[?rate=B]`), terms (a cap),
// camera-orbit ("θ φ r", controls.js), up ("x y z" or an axis), background
// (a CSS colour), auto-rotate (boolean, or degrees per second), poster (an
// image shown until the model draws; without it the archive's own poster,
// which comes with the head), hud ("none" hides it). Events:
// progress {bytes, total, terms, shown}, load, error {message}. Every
// element on the page decodes in one shared worker pool (pool.js), and one
// that is out of view reads its archive's head only, until it scrolls near.

import { FetchSource } from './source.js';
import { Viewer } from './viewer.js';
import { HUD_CSS, Hud, errorText } from './hud.js';
import { parseOrbit, parseUp } from './controls.js';
import { pool } from './pool.js';
import { archiveSources } from './routes.js';

const CSS = `
:host { display: block; position: relative; width: 100%; aspect-ratio: 4 / 3; overflow: hidden; background: #141418; contain: content; outline: none; }
:host([hidden]) { display: none; }
canvas { display: block; width: 100%; height: 100%; }
.poster { position: absolute; inset: 0; width: 100%; height: 100%; object-fit: contain; pointer-events: none; }
.poster[hidden] { display: none; }
:host([hud=none]) .lfm-hud { display: none; }
.lfm-hud { font-size: 12px; min-width: 12rem; }
${HUD_CSS}`;

// Model-viewer turns at 30°/s by default; so does `auto-rotate` alone.
const AUTO_ROTATE_DEG = 30;

// Start fetching past the head within half a viewport of being seen, so a
// reader scrolling at an ordinary pace finds it already sharpening.
const NEAR = '50% 0px';

let observer = null;
function watch(el) {
  if (typeof IntersectionObserver === 'undefined') return el.setNear(true);
  if (!observer) {
    observer = new IntersectionObserver((entries) => {
      for (const e of entries) e.target.setNear(e.isIntersecting);
    }, { rootMargin: NEAR });
  }
  observer.observe(el);
}

/** A CSS colour as [r, g, b] in 0–1, or null. */
function cssColour(text) {
  if (!text) return null;
  const ctx = document.createElement('canvas').getContext('2d');
  ctx.fillStyle = '#000';
  ctx.fillStyle = text;
  const v = ctx.fillStyle; // "#rrggbb" or "rgba(r, g, b, a)"
  if (v.startsWith('#')) return [1, 3, 5].map((i) => parseInt(v.slice(i, i + 2), 16) / 255);
  const m = /rgba?\(([^)]+)\)/.exec(v);
  return m ? m[1].split(',').slice(0, 3).map((x) => Number(x) / 255) : null;
}

export class LfmViewer extends HTMLElement {
  static observedAttributes = ['src', 'terms', 'camera-orbit', 'up', 'background', 'auto-rotate', 'poster'];

  constructor() {
    super();
    const root = this.attachShadow({ mode: 'open' });
    root.innerHTML = `<style>${CSS}</style><canvas part="canvas"></canvas><img class="poster" part="poster" alt="" hidden><div class="hud" part="hud"></div>`;
    this.canvas = root.querySelector('canvas');
    this.posterImg = root.querySelector('.poster');
    this.hudEl = root.querySelector('.hud');
    this.viewer = null;
    this.live = false;
    this.near = false;
    this.sent = { bytes: -1, terms: -1 };
  }

  connectedCallback() {
    if (!this.hasAttribute('tabindex')) this.tabIndex = 0;
    this.live = true;
    this.start();
    watch(this);
  }

  disconnectedCallback() {
    this.live = false;
    observer?.unobserve(this);
    this.stop();
  }

  attributeChangedCallback(name, old, value) {
    // Before connectedCallback (an upgrade reports every attribute) there is nothing to change.
    if (!this.live || old === value) return;
    const v = this.viewer;
    if (name === 'poster') this.showPoster(!v || (!v.s.coarse && v.s.termsShown === 0));
    else if (name === 'background' && v) {
      v.renderer.background = cssColour(value) || [0.08, 0.08, 0.1];
      v.dirty = true;
    } else if ((name === 'camera-orbit' || name === 'up') && v) {
      v.orbit.override = { up: parseUp(this.getAttribute('up')), orbit: parseOrbit(this.getAttribute('camera-orbit')) };
      v.orbit.open();
      v.dirty = true;
    } else if (name === 'auto-rotate' && v) v.orbit.autoRotate = this.rotation();
    else {
      this.stop();
      this.start();
    }
  }

  rotation() {
    if (!this.hasAttribute('auto-rotate')) return 0;
    const deg = parseFloat(this.getAttribute('auto-rotate'));
    return ((Number.isFinite(deg) ? deg : AUTO_ROTATE_DEG) * Math.PI) / 180;
  }

  /** The `poster` attribute's image, else the archive's own (its manifest's), until the model draws. */
  showPoster(show) {
    const url = this.getAttribute('poster') || this.archivePoster;
    if (url && this.posterImg.getAttribute('src') !== url) this.posterImg.src = url;
    this.posterImg.hidden = !(show && url);
  }

  /** The manifest's poster as an object URL (it arrives with the head). */
  takePoster(manifest) {
    const p = manifest && manifest.poster;
    if (!p || typeof p.data !== 'string') return;
    try {
      const bin = atob(p.data);
      const bytes = new Uint8Array(bin.length);
      for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
      this.dropPoster();
      this.archivePoster = URL.createObjectURL(new Blob([bytes], { type: p.type }));
      const v = this.viewer;
      this.showPoster(!v || (!v.s.coarse && v.s.termsShown === 0));
    } catch {
      // Not base64: the validator names it; the element just shows no poster.
    }
  }

  dropPoster() {
    if (this.archivePoster) URL.revokeObjectURL(this.archivePoster);
    this.archivePoster = null;
  }

  start() {
    const src = this.getAttribute('src');
    this.sent = { bytes: -1, terms: -1 };
    this.showPoster(true);
    if (!src) return;
    let hud = null;
    try {
      const { file, stream } = archiveSources(src, document.baseURI);
      this.viewer = new Viewer(this.canvas, new FetchSource(file), {
        stream,
        terms: Number(this.getAttribute('terms')) || Infinity,
        background: cssColour(this.getAttribute('background')),
        up: parseUp(this.getAttribute('up')),
        orbit: parseOrbit(this.getAttribute('camera-orbit')),
        autoRotate: this.rotation(),
        keys: this,
        wheel: (e) => e.ctrlKey || e.metaKey || this.matches(':focus'),
        visible: this.near,
        on: {
          change: (s) => {
            hud?.update(s);
            if (s.bytes !== this.sent.bytes || s.termsArrived !== this.sent.terms) {
              this.sent = { bytes: s.bytes, terms: s.termsArrived };
              this.dispatchEvent(new CustomEvent('progress', { detail: { bytes: s.bytes, total: s.total, terms: s.termsArrived, shown: s.termsShown } }));
            }
          },
          drawn: (s) => {
            if (s.coarse || s.termsShown > 0) this.showPoster(false);
          },
          manifest: (m) => this.takePoster(m),
          load: (s) => this.dispatchEvent(new CustomEvent('load', { detail: { bytes: s.bytes, terms: s.termsArrived } })),
          error: () => {
            // After this task: the HUD's text has the terms kept before it.
            queueMicrotask(() => this.dispatchEvent(new CustomEvent('error', { detail: { message: errorText(this.viewer.s) } })));
          },
        },
      });
      hud = new Hud(this.hudEl, this.viewer, { title: this.getAttribute('title') || src, help: 'drag: orbit · ctrl+wheel or pinch: zoom · R: reset · U: up' });
    } catch (err) {
      // No WebGL2, a bad URL: said in the HUD and as an event.
      this.hudEl.className = 'hud lfm-hud';
      this.hudEl.innerHTML = '<div class="row message error"></div>';
      this.hudEl.firstChild.textContent = err.message;
      this.failure = err.message;
      queueMicrotask(() => this.dispatchEvent(new CustomEvent('error', { detail: { message: err.message } })));
    }
  }

  stop() {
    this.viewer?.destroy();
    this.viewer = null;
    this.dropPoster();
  }

  /** Called by the page's IntersectionObserver. */
  setNear(near) {
    this.near = near;
    this.viewer?.setVisible(near);
  }

  // The page's script interface (window.lfm's), for tests and scripts.
  state() {
    // `poster`: the image on show, or null.
    if (this.viewer) return { ...this.viewer.state(), poster: this.posterImg.hidden ? null : this.posterImg.src };
    return { phase: 'error', error: this.failure || 'no src', notes: [], termsShown: 0, termsArrived: 0, declaredTerms: 0 };
  }
  setCamera(cam) {
    this.viewer?.setCamera(cam);
  }
  setTerms(k) {
    this.viewer?.setTerms(k);
  }
  pixels() {
    return this.viewer ? this.viewer.pixels() : null;
  }

  /** The shared decoder pool, as tests and the HUD see it. */
  static poolState() {
    const p = pool();
    return { size: p.size, workers: p.workers.length, sessions: p.workers.reduce((n, w) => n + w.sessions.size, 0) };
  }
}

if (!customElements.get('lfm-viewer')) customElements.define('lfm-viewer', LfmViewer);
