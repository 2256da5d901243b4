// Comparing the render with the photos it replaces: a capture folder read
// over HTTP (nerfstudio / Blender `transforms_train.json` and
// `transforms_test.json`, photos beside them), the capture camera nearest
// the current view, and the photo's PSNR against the render, on the rule
// `lfm eval` uses: 8-bit sRGB over the pixels whose photo alpha exceeds
// one half (every pixel of a photo without alpha), the render's empty
// pixels black.

/** One transforms file's cameras, as the renderer's camera objects plus { name, split, photo }. */
export function parseTransforms(json, base, split) {
  const top = json || {};
  const out = [];
  (top.frames || []).forEach((f, i) => {
    const k = { ...top, ...f };
    const w = Number(k.w);
    const h = Number(k.h);
    if (!(w >= 1 && h >= 1)) throw new Error(`${split}: frame ${i} has no image size (w, h)`);
    const fx = k.fl_x !== undefined ? Number(k.fl_x) : 0.5 * w / Math.tan(0.5 * Number(k.camera_angle_x));
    const fy = k.fl_y !== undefined ? Number(k.fl_y) : k.camera_angle_y !== undefined ? 0.5 * h / Math.tan(0.5 * Number(k.camera_angle_y)) : fx;
    const m = f.transform_matrix;
    if (!(fx > 0 && fy > 0) || !Array.isArray(m) || m.length < 3) throw new Error(`${split}: frame ${i} has no focal length or pose`);
    // Camera to world (OpenGL axes: +y up, −z forward); ours are +y down,
    // +z forward, so rows 1 and 2 of Rᵀ change sign (capture/nerf.rs).
    const col = (j) => [m[0][j], m[1][j], m[2][j]];
    const rows = [col(0), col(1).map((v) => -v), col(2).map((v) => -v)];
    const centre = [m[0][3], m[1][3], m[2][3]];
    const translation = rows.map((r) => -(r[0] * centre[0] + r[1] * centre[1] + r[2] * centre[2]));
    const path = String(f.file_path || '');
    const file = /\.[a-z0-9]+$/i.test(path) ? path : `${path}.png`;
    out.push({
      name: path.split('/').pop().replace(/\.[a-z0-9]+$/i, '') || `frame_${i}`,
      split,
      photo: new URL(file, base).href,
      centre,
      width: Math.round(w),
      height: Math.round(h),
      fx,
      fy,
      cx: k.cx !== undefined ? Number(k.cx) : 0.5 * w,
      cy: k.cy !== undefined ? Number(k.cy) : 0.5 * h,
      rotation: rows.flat(),
      translation,
    });
  });
  return out;
}

/** Every camera of the capture folder at `url` (train, then test); throws with what is missing. */
export async function loadCapture(url) {
  const base = new URL(url.endsWith('/') ? url : `${url}/`, location.href);
  const cams = [];
  const missing = [];
  for (const split of ['train', 'test']) {
    const at = new URL(`transforms_${split}.json`, base);
    const res = await fetch(at).catch(() => null);
    if (!res || !res.ok) {
      missing.push(`${at.href} (${res ? `HTTP ${res.status}` : 'unreachable'})`);
      continue;
    }
    cams.push(...parseTransforms(await res.json(), at, split));
  }
  if (!cams.length) throw new Error(`no capture cameras: ${missing.join(', ')}`);
  return cams;
}

/** The camera whose direction from `target` is nearest `eye`'s (then the nearest distance). */
export function nearestCamera(cams, eye, target) {
  const dir = (p) => {
    const d = [p[0] - target[0], p[1] - target[1], p[2] - target[2]];
    const l = Math.hypot(...d) || 1;
    return [d[0] / l, d[1] / l, d[2] / l, l];
  };
  const e = dir(eye);
  let best = null;
  let score = -Infinity;
  cams.forEach((c, i) => {
    const d = dir(c.centre);
    const s = e[0] * d[0] + e[1] * d[1] + e[2] * d[2] - 1e-6 * Math.abs(Math.log(d[3] / e[3]));
    if (s > score) {
      score = s;
      best = i;
    }
  });
  return best;
}

/** A photo's RGBA bytes at its own size, as decoded (no colour conversion, not premultiplied). */
export async function photoPixels(url) {
  const res = await fetch(url);
  if (!res.ok) throw new Error(`${url}: HTTP ${res.status}`);
  const bmp = await createImageBitmap(await res.blob(), { colorSpaceConversion: 'none', premultiplyAlpha: 'none' });
  const c = new OffscreenCanvas(bmp.width, bmp.height);
  const ctx = c.getContext('2d', { colorSpace: 'srgb' });
  ctx.drawImage(bmp, 0, 0);
  return { width: bmp.width, height: bmp.height, rgba: ctx.getImageData(0, 0, bmp.width, bmp.height).data };
}

/**
 * PSNR (dB, 8-bit sRGB) of the render `got` (RGBA rows, top first, empty
 * pixels black) against the photo, over the pixels whose alpha exceeds one
 * half; with `hasAlpha` false, over every pixel.
 */
export function psnr(got, photo, hasAlpha) {
  let se = 0;
  let n = 0;
  for (let i = 0; i < photo.length; i += 4) {
    if (hasAlpha && photo[i + 3] <= 127) continue;
    for (let c = 0; c < 3; c++) {
      const d = (got[i + c] - photo[i + c]) / 255;
      se += d * d;
    }
    n += 3;
  }
  if (!n) return NaN;
  return se > 0 ? -10 * Math.log10(se / n) : Infinity;
}

/** Whether any pixel of the photo is less than opaque (a masked capture). */
export function hasAlpha(rgba) {
  for (let i = 3; i < rgba.length; i += 4) if (rgba[i] !== 255) return true;
  return false;
}
