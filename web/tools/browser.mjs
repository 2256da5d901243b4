// Drives Debian's Chromium (playwright-core) through the viewer, for the
// browser tests in tests/web.rs and for the README's screenshots.
//
//   node web/tools/browser.mjs SPEC.json
//
// SPEC: { url, out (a folder), cameras (optional: [{ name, camera }], a
// pinhole camera as window.lfm.setCamera takes it), capture: [{ when, terms, name }],
// screenshot: [{ when, name }], webgpu (bool), timeout_ms, viewport,
// targets (optional: CSS selectors of <lfm-viewer> elements to wait on and
// capture instead of the page's window.lfm; captures are then named
// TARGET-CAMERA-NAME with the selector's id), hold_ms (a pause after the
// last point, to see what an out-of-view element does), attrs ([selector,
// name, value] set on elements once the page is up), then (a selector:
// scrolled into view after that, and waited on until done), compare (true:
// after the last point, window.lfm.compare() — the photo nearest the view
// and its PSNR — into result.compare) }.
// `when` is "term1" (the first term on screen), "done" (every term on
// screen), or "error" (the page reports one). For each capture it writes
// CAMERA-NAME.rgba (the canvas, RGBA rows top first, drawn with `terms`
// terms from each camera; NAME.rgba without cameras)
// and, at the end, result.json: the page's state at each point (and every
// <lfm-viewer>'s, by id, with the shared decoder pool's), console errors,
// every request's URL and Range header, and the adapter. Exit status 0 unless the browser could not run.

import { chromium } from 'playwright-core';
import { readFileSync, writeFileSync, mkdirSync } from 'node:fs';
import { join } from 'node:path';

const spec = JSON.parse(readFileSync(process.argv[2], 'utf8'));
mkdirSync(spec.out, { recursive: true });
const args = [
  '--headless=new', '--no-sandbox', '--disable-gpu-sandbox', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync', '--disable-quic',
  '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
];
if (spec.webgpu) args.push('--enable-unsafe-webgpu');
const result = { points: {}, console: [], pageErrors: [] };

// Opens the page; resolves once window.lfm exists (the page sets it even
// when it cannot render, with the reason). If it never appears, the page's
// text is kept in result.json.
async function open() {
  const browser = await chromium.launch({ executablePath: process.env.LFM_CHROMIUM || '/usr/bin/chromium', args, headless: true });
  const page = await browser.newPage({ viewport: spec.viewport || { width: 900, height: 700 } });
  page.on('console', (m) => { if (m.type() === 'error' || m.type() === 'warning') result.console.push(m.text()); });
  page.on('pageerror', (e) => result.pageErrors.push(String(e)));
  result.requests = [];
  page.on('request', (r) => result.requests.push({ url: r.url(), range: r.headers().range ?? null }));
  await page.goto(spec.url);
  try {
    await page.waitForFunction((ts) => ts.every((t) => (t ? typeof document.querySelector(t)?.state === 'function' : !!window.lfm)), targets, { timeout: 60000 });
  } catch (err) {
    result.startup = await page.evaluate(() => document.body.innerText).catch((e) => String(e));
    await browser.close();
    throw err;
  }
  return { browser, page };
}

const targets = spec.targets && spec.targets.length ? spec.targets : [null];
const tname = (t) => (t ? t.replace(/^#/, '') : null);

let browser;
try {
  const opened = await open();
  browser = opened.browser;
  const page = opened.page;
  const timeout = spec.timeout_ms || 120000;
  const cameras = spec.cameras && spec.cameras.length ? spec.cameras : [null];
  // In the page: the viewer a selector names (null: the page's own).
  await page.evaluate(() => { window.__viewerOf = (t) => (t ? document.querySelector(t) : window.lfm); });
  await page.evaluate((list) => list.forEach(([sel, name, value]) => document.querySelector(sel).setAttribute(name, value)), spec.attrs || []);
  if (cameras[0]) await page.evaluate(([c, ts]) => ts.forEach((t) => window.__viewerOf(t).setCamera(c)), [cameras[0].camera, targets]);
  const when = {
    term1: (ts) => ts.every((t) => { const s = window.__viewerOf(t).state(); return s.termsShown >= 1 || !!s.error; }),
    done: (ts) => ts.every((t) => { const s = window.__viewerOf(t).state(); return (s.declaredTerms > 0 && s.termsShown >= s.declaredTerms && s.phase === 'loaded') || !!s.error; }),
    error: (ts) => ts.every((t) => !!window.__viewerOf(t).state().error),
  };
  // Every element's state by id, and the pool they share.
  const everything = () => page.evaluate(() => {
    const els = {};
    document.querySelectorAll('lfm-viewer').forEach((el, i) => { els[el.id || `#${i}`] = el.state(); });
    const pool = customElements.get('lfm-viewer')?.poolState?.() ?? null;
    return { elements: els, pool };
  });
  const points = [...new Set([...(spec.capture || []).map((c) => c.when), ...(spec.screenshot || []).map((c) => c.when)])];
  const order = ['term1', 'done', 'error'].filter((p) => points.includes(p));
  for (const p of order) {
    try {
      await page.waitForFunction(when[p], targets, { timeout, polling: 20 });
    } catch (err) {
      // Where it stood: bytes, terms, notes.
      result.stuck = { at: p, state: await page.evaluate((ts) => ts.map((t) => window.__viewerOf(t).state()), targets).catch((e) => String(e)), all: await everything().catch((e) => String(e)) };
      throw err;
    }
    const states = await page.evaluate((ts) => ts.map((t) => window.__viewerOf(t).state()), targets);
    result.points[p] = states[0];
    if (targets[0]) result.points[p] = { ...states[0], ...(await everything()) };
    for (const st of states) if (st.error && p !== 'error') throw new Error(`the page reports: ${st.error}`);
    for (const c of (spec.capture || []).filter((x) => x.when === p)) {
      for (const t of targets) {
        for (const cam of cameras) {
          // One evaluate: the camera, the term count and the read happen in one task.
          const px = await page.evaluate(([k, cm, tt]) => {
            const v = window.__viewerOf(tt);
            const before = v.state().termsWanted;
            if (cm) v.setCamera(cm);
            if (k !== undefined && k !== null) v.setTerms(k);
            const out = v.pixels();
            v.setTerms(before);
            return out;
          }, [c.terms, cam && cam.camera, t]);
          const name = [tname(t), cam && cam.name, c.name].filter(Boolean).join('-');
          writeFileSync(join(spec.out, `${name}.rgba`), Buffer.from(px.rgba, 'base64'));
          result.points[`${p}:${name}`] = { width: px.width, height: px.height, terms: px.terms };
        }
      }
    }
    for (const s of (spec.screenshot || []).filter((x) => x.when === p)) {
      await page.screenshot({ path: join(spec.out, `${s.name}.png`) });
    }
  }
  if (spec.hold_ms) {
    await page.waitForTimeout(spec.hold_ms);
    result.held = await everything();
    result.heldRequests = result.requests.length;
  }
  if (spec.compare) result.compare = await page.evaluate(() => window.lfm.compare());
  if (spec.then) {
    await page.evaluate((t) => document.querySelector(t).scrollIntoView(), spec.then);
    await page.waitForFunction(when.done, [spec.then], { timeout, polling: 20 });
    result.then = await everything();
  }
  result.adapter = await page.evaluate(() => {
    const gl = document.createElement('canvas').getContext('webgl2');
    const ext = gl && gl.getExtension('WEBGL_debug_renderer_info');
    return gl ? (ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER)) : 'no WebGL2';
  });
} finally {
  writeFileSync(join(spec.out, 'result.json'), JSON.stringify(result, null, 1));
  if (browser) await browser.close();
}
