// The heads-up display of a viewer: title, progress, terms (with a slider
// to show fewer), frame cost and GPU bytes, the last note or the error.
// The page and each <lfm-viewer> build one into their own container.

import { fmtBytes } from './viewer.js';

export const HUD_CSS = `
.lfm-hud { position: absolute; left: .6rem; top: .6rem; padding: .5rem .7rem; min-width: 16rem; max-width: calc(100% - 2.6rem); box-sizing: border-box; color: #eee; background: rgba(0, 0, 0, .55); border-radius: 6px; font: 13px/1.4 system-ui, sans-serif; font-variant-numeric: tabular-nums; }
.lfm-hud .row { margin: .15rem 0; overflow-wrap: anywhere; }
.lfm-hud .track { height: 6px; background: #444; border-radius: 3px; overflow: hidden; }
.lfm-hud .bar { height: 100%; width: 0; background: #6cf; }
.lfm-hud .message.error { color: #ff8080; font-weight: 600; }
.lfm-hud input[type=range] { width: 100%; }
.lfm-hud small { color: #aaa; }
`;

export class Hud {
  /** `viewer`: the Viewer whose slider it drives; `help`: the controls line. */
  constructor(container, viewer, { title = '', help = 'drag: orbit · wheel/pinch: zoom · R: reset · U: up axis' } = {}) {
    this.viewer = viewer;
    container.classList.add('lfm-hud');
    container.innerHTML = `<div class="row"><strong class="title"></strong></div>
<div class="row track"><div class="bar"></div></div>
<div class="row bytes"></div><div class="row terms"></div>
<div class="row"><input class="slider" type="range" min="1" max="1" step="1" value="1" disabled aria-label="terms in use"></div>
<div class="row fps"></div><div class="row message" role="status"></div>
<div class="row"><small class="help"></small></div>`;
    const q = (c) => container.querySelector(`.${c}`);
    this.el = { title: q('title'), bar: q('bar'), bytes: q('bytes'), terms: q('terms'), slider: q('slider'), fps: q('fps'), message: q('message'), help: q('help') };
    this.el.title.textContent = title;
    this.el.help.textContent = help;
    this.key = '';
    this.el.slider.addEventListener('input', () => {
      const v = Number(this.el.slider.value);
      viewer.setTerms(v >= viewer.s.termsArrived ? null : v);
    });
  }

  /** What the HUD says of `state`; rewritten only when it changes. */
  update(s) {
    const key = [s.bytes, s.total, s.termsArrived, s.termsShown, s.termsWanted, s.error, s.notes.length, s.drawMs.toFixed(1), Math.round(s.drawnPerSecond), s.phase, s.gpuBytes].join('|');
    if (key === this.key) return;
    this.key = key;
    const e = this.el;
    const frac = s.total ? s.bytes / s.total : 0;
    e.bar.style.width = `${(100 * frac).toFixed(1)}%`;
    e.bytes.textContent = `${fmtBytes(s.bytes)} of ${fmtBytes(s.total)}`;
    e.terms.textContent = `terms ${s.termsShown} shown · ${s.termsArrived} of ${s.declaredTerms} arrived${s.coarse && s.termsArrived === 0 ? ' · coarse level' : ''}`;
    const per = s.gpuTermBytes.length ? ` (${fmtBytes(s.gpuTermBytes.reduce((a, b) => a + b, 0) / s.gpuTermBytes.length)} per term)` : '';
    e.fps.textContent = `frame ${s.drawMs.toFixed(1)} ms (${s.fps.toFixed(1)} fps) · drawn ${s.drawnPerSecond.toFixed(0)}/s · GPU ${fmtBytes(s.gpuBytes)}${per}`;
    e.slider.max = String(Math.max(s.termsArrived, 1));
    e.slider.disabled = s.termsArrived < 1;
    e.slider.value = String(s.termsWanted === null ? s.termsArrived : s.termsWanted);
    if (s.error) {
      e.message.textContent = errorText(s);
      e.message.className = 'row message error';
    } else {
      e.message.textContent = s.notes.length ? s.notes[s.notes.length - 1] : '';
      e.message.className = 'row message';
    }
  }
}

/** The error as the HUD shows it (and the element's error event carries). */
export function errorText(s) {
  return `${s.error}${s.termsArrived ? ` — showing the ${s.termsArrived} term(s) decoded before it` : ''}`;
}
