// The page: the archive list, or the viewer for `?archive=NAME` (lfm-serve)
// or `?url=URL` (any host that serves byte ranges), a Viewer (viewer.js)
// filling the window with its HUD.
//
// Parameters: archive, url, stream=1 (lfm-serve's stream route), rate=B
// (bytes/s, with stream), terms=K (stop after K terms), bg=RRGGBB, size=WxH,
// capture=URL (a capture folder served beside it: P compares the view with
// the nearest photo).

import { FetchSource, FileSource } from './source.js';
import { route } from './routes.js';
import { Viewer, fmtBytes } from './viewer.js';
import { HUD_CSS, Hud } from './hud.js';
import { hasAlpha, loadCapture, nearestCamera, photoPixels, psnr } from './compare.js';

const params = new URLSearchParams(location.search);
const $ = (id) => document.getElementById(id);
const style = document.createElement('style');
style.textContent = HUD_CSS;
document.head.append(style);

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
      if (a.poster) {
        // The archive's poster, from its manifest (lfm-serve's poster route).
        const img = document.createElement('img');
        img.src = a.poster.replace(/^\//, '');
        img.alt = '';
        img.loading = 'lazy';
        img.className = 'thumb';
        link.prepend(img);
      }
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
    if (f) startViewer(new FileSource(f), null, f.name);
  });
}

function startViewer(source, streamUrl, title) {
  $('list').hidden = true;
  $('viewer').hidden = false;
  const h = params.get('bg');
  const background = h && /^[0-9a-f]{6}$/i.test(h) ? [0, 2, 4].map((i) => parseInt(h.slice(i, i + 2), 16) / 255) : null;
  let size = null;
  if (params.get('size')) {
    const [w, hh] = params.get('size').split('x').map(Number);
    if (w > 0 && hh > 0) size = [w, hh];
  }
  let hud = null;
  const viewer = new Viewer($('canvas'), source, {
    stream: streamUrl,
    terms: Number(params.get('terms')) || Infinity,
    background,
    size,
    worker: params.get('worker') !== '0',
    on: { change: (s) => hud?.update(s) },
  });
  hud = new Hud($('hud'), viewer, { title, help: 'drag: orbit · wheel/pinch: zoom · R: reset · U: up axis · P: compare with the photos' });
  const compare = comparer(viewer);
  // Tests and scripts: read the state, fix the camera, read the pixels.
  window.lfm = {
    state: () => ({ ...viewer.state(), compare: compare.state() }),
    setCamera: (cam) => viewer.setCamera(cam),
    setTerms: (k) => viewer.setTerms(k),
    pixels: () => viewer.pixels(),
    compare: (i) => compare.open(i),
  };
}

/**
 * P: the capture camera nearest the view, its photo over the render (drag
 * moves the split), and their PSNR; , and . step through the cameras; P or
 * Escape go back to the orbit. The capture is `&capture=URL`.
 */
function comparer(viewer) {
  const url = params.get('capture');
  let cams = null;
  let failed = null;
  let at = null; // camera index while comparing
  let result = null;
  const overlay = document.createElement('img');
  overlay.id = 'photo';
  overlay.alt = 'the capture photo';
  overlay.hidden = true;
  $('viewer').insertBefore(overlay, $('hud'));
  // The line between photo (left) and render (right).
  const line = document.createElement('div');
  line.id = 'split';
  line.hidden = true;
  $('viewer').insertBefore(line, $('hud'));
  let split = 0.5;
  const place = () => {
    overlay.style.clipPath = `inset(0 ${(100 * (1 - split)).toFixed(2)}% 0 0)`;
    line.style.left = `${split * overlay.offsetWidth - 1}px`;
    line.style.height = overlay.style.height;
    line.hidden = overlay.hidden;
  };
  overlay.addEventListener('pointermove', (e) => {
    if (!e.buttons) return;
    const r = overlay.getBoundingClientRect();
    split = Math.min(1, Math.max(0, (e.clientX - r.left) / r.width));
    place();
  });
  const ready = url
    ? loadCapture(url).then((c) => {
      cams = c;
      viewer.s.notes.push(`capture: ${c.length} cameras from ${url} (P: compare with the nearest photo)`);
    }).catch((err) => {
      failed = err.message;
      viewer.s.notes.push(`capture: ${err.message}`);
    })
    : Promise.resolve();
  async function show(i) {
    at = i;
    result = null;
    const cam = cams[i];
    viewer.setCamera(cam);
    overlay.src = cam.photo;
    overlay.style.width = `${cam.width}px`;
    overlay.style.height = `${cam.height}px`;
    overlay.hidden = false;
    overlay.onload = place;
    place();
    const photo = await photoPixels(cam.photo);
    if (at !== i) return result;
    if (photo.width !== cam.width || photo.height !== cam.height) throw new Error(`${cam.photo} is ${photo.width}×${photo.height}, its camera ${cam.width}×${cam.height}`);
    // The render on black, where `lfm eval` counts empty pixels as black.
    const got = viewer.rgba([0, 0, 0]);
    const terms = viewer.s.termsShown;
    result = { camera: cam.name, split: cam.split, index: i, terms, psnr: psnr(got, photo.rgba, hasAlpha(photo.rgba)) };
    viewer.s.notes.push(`photo ${cam.name} (${cam.split}), K = ${terms}: ${result.psnr.toFixed(2)} dB · , . other photos · P back`);
    return result;
  }
  function close() {
    at = null;
    result = null;
    overlay.hidden = true;
    line.hidden = true;
    viewer.freeCamera();
  }
  async function open(i) {
    await ready;
    if (!cams) throw new Error(failed || 'no capture: open the page with &capture=URL of a capture folder');
    const o = viewer.orbit;
    return show(i ?? nearestCamera(cams, o.eye(), o.target));
  }
  window.addEventListener('keydown', (e) => {
    if (e.key === 'p' || e.key === 'P') {
      if (at !== null) close();
      else open().catch((err) => viewer.s.notes.push(err.message));
    } else if (e.key === 'Escape' && at !== null) close();
    else if ((e.key === ',' || e.key === '.') && at !== null) {
      show((at + (e.key === '.' ? 1 : cams.length - 1)) % cams.length).catch((err) => viewer.s.notes.push(err.message));
    }
  });
  return { open, state: () => (at === null ? null : { ...result, index: at }) };
}

function main() {
  const name = params.get('archive');
  const url = params.get('url');
  if (name) {
    const stream = params.get('stream') === '1' ? `${route('stream', name)}${params.get('rate') ? `?rate=${encodeURIComponent(params.get('rate'))}` : ''}` : null;
    startViewer(new FetchSource(new URL(route('file', name), location.href).href), stream, name);
  } else if (url) {
    startViewer(new FetchSource(new URL(url, location.href).href), null, url);
  } else {
    showList();
  }
}

try {
  main();
} catch (err) {
  // No viewer (no WebGL2, say): say so on the page and to scripts.
  $('viewer').hidden = false;
  $('hud').className = 'lfm-hud';
  const m = document.createElement('div');
  m.className = 'row message error';
  m.textContent = err.message;
  $('hud').replaceChildren(m);
  const state = { phase: 'error', error: err.message, notes: [], termsShown: 0, termsArrived: 0, declaredTerms: 0 };
  window.lfm = { state: () => ({ ...state }), setCamera() {}, setTerms() {}, pixels: () => null };
}
