// Drives Debian's Chromium (playwright-core) through the viewer, for the
// browser tests in tests/web.rs and for the README's screenshots.
//
//   node web/tools/browser.mjs SPEC.json
//
// SPEC: { url, out (a folder), cameras (optional: [{ name, camera }], a
// pinhole camera as window.lfm.setCamera takes it), capture: [{ when, terms, name }],
// screenshot: [{ when, name }], webgpu (bool), timeout_ms }.
// `when` is "term1" (the first term on screen), "done" (every term on
// screen), or "error" (the page reports one). For each capture it writes
// CAMERA-NAME.rgba (the canvas, RGBA rows top first, drawn with `terms`
// terms from each camera; NAME.rgba without cameras)
// and, at the end, result.json: the page's state at each point, console
// errors, and the adapter. Exit status 0 unless the browser could not run.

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
  await page.goto(spec.url);
  try {
    await page.waitForFunction(() => !!window.lfm, null, { timeout: 60000 });
  } catch (err) {
    result.startup = await page.evaluate(() => document.body.innerText).catch((e) => String(e));
    await browser.close();
    throw err;
  }
  return { browser, page };
}

let browser;
try {
  const opened = await open();
  browser = opened.browser;
  const page = opened.page;
  const timeout = spec.timeout_ms || 120000;
  const cameras = spec.cameras && spec.cameras.length ? spec.cameras : [null];
  if (cameras[0]) await page.evaluate((c) => window.lfm.setCamera(c), cameras[0].camera);
  const when = {
    term1: () => { const s = window.lfm.state(); return s.termsShown >= 1 || !!s.error; },
    done: () => { const s = window.lfm.state(); return (s.declaredTerms > 0 && s.termsShown >= s.declaredTerms && s.phase === 'loaded') || !!s.error; },
    error: () => !!window.lfm.state().error,
  };
  const points = [...new Set([...(spec.capture || []).map((c) => c.when), ...(spec.screenshot || []).map((c) => c.when)])];
  const order = ['term1', 'done', 'error'].filter((p) => points.includes(p));
  for (const p of order) {
    try {
      await page.waitForFunction(when[p], null, { timeout, polling: 20 });
    } catch (err) {
      // Where it stood: bytes, terms, notes.
      result.stuck = { at: p, state: await page.evaluate(() => window.lfm.state()).catch((e) => String(e)) };
      throw err;
    }
    result.points[p] = await page.evaluate(() => window.lfm.state());
    if (result.points[p].error && p !== 'error') throw new Error(`the page reports: ${result.points[p].error}`);
    for (const c of (spec.capture || []).filter((x) => x.when === p)) {
      for (const cam of cameras) {
        // One evaluate: the camera, the term count and the read happen in one task.
        const px = await page.evaluate(([k, cm]) => {
          const before = window.lfm.state().termsWanted;
          if (cm) window.lfm.setCamera(cm);
          if (k !== undefined && k !== null) window.lfm.setTerms(k);
          const out = window.lfm.pixels();
          window.lfm.setTerms(before);
          return out;
        }, [c.terms, cam && cam.camera]);
        const name = cam ? `${cam.name}-${c.name}` : c.name;
        writeFileSync(join(spec.out, `${name}.rgba`), Buffer.from(px.rgba, 'base64'));
        result.points[`${p}:${name}`] = { width: px.width, height: px.height, terms: px.terms };
      }
    }
    for (const s of (spec.screenshot || []).filter((x) => x.when === p)) {
      await page.screenshot({ path: join(spec.out, `${s.name}.png`) });
    }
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
