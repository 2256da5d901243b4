// Orbit camera, as the native viewer's: it opens at the archive's default
// view (a capture camera the manifest names) turning about the capture's up
// direction, or, for an archive that says neither, at a fixed view of the
// bounding sphere with +Y up. Drag (mouse, one finger) orbits, wheel or
// pinch zooms, R resets, U cycles the up axis (the archive's, +Y, +Z).
// An embedding page may name the up axis and the opening orbit instead
// (`<lfm-viewer up camera-orbit>`) and turn the model slowly (auto-rotate).

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => {
  const l = Math.hypot(a[0], a[1], a[2]);
  return l > 0 ? [a[0] / l, a[1] / l, a[2] / l] : a;
};

/** A pinhole camera looking from `eye` at `target` (+x right, +y down, +z forward). */
export function lookAt(eye, target, up, fovX, width, height) {
  const f = norm(sub(target, eye));
  let r = cross(f, up);
  if (Math.hypot(...r) < 1e-6) r = cross(f, Math.abs(f[0]) < 0.9 ? [1, 0, 0] : [0, 1, 0]);
  r = norm(r);
  const d = cross(f, r);
  const rotation = [...r, ...d, ...f]; // rows
  const translation = [0, 1, 2].map((i) => -(rotation[3 * i] * eye[0] + rotation[3 * i + 1] * eye[1] + rotation[3 * i + 2] * eye[2]));
  const fx = (0.5 * width) / Math.tan(0.5 * fovX);
  return { width, height, fx, fy: fx, cx: 0.5 * width, cy: 0.5 * height, rotation, translation };
}

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const unit = (v) => (Array.isArray(v) && v.length === 3 && v.every(Number.isFinite) && Math.hypot(...v) > 1e-6 ? norm(v) : null);
const AXES = ['archive', 'y', 'z'];

/**
 * `camera-orbit`: "θ φ r" as model-viewer writes it — θ the azimuth about up
 * counted from the opening view's, φ the polar angle from up (90deg: level),
 * r a distance or a percentage of the opening's; any of them `auto`. Angles
 * in deg or rad (bare numbers are degrees). Returns { yaw, polar, distance,
 * distanceScale } with nulls for auto, or null when it cannot be read.
 */
export function parseOrbit(text) {
  if (!text) return null;
  const parts = String(text).trim().split(/\s+/);
  if (parts.length > 3) return null;
  const angle = (p) => {
    if (p === undefined || p === 'auto') return null;
    const m = /^(-?[\d.]+(?:e-?\d+)?)(deg|rad)?$/.exec(p);
    if (!m) return NaN;
    const v = Number(m[1]);
    return m[2] === 'rad' ? v : (v * Math.PI) / 180;
  };
  const out = { yaw: angle(parts[0]), polar: angle(parts[1]), distance: null, distanceScale: null };
  const r = parts[2];
  if (r !== undefined && r !== 'auto') {
    const m = /^([\d.]+(?:e-?\d+)?)(%|m)?$/.exec(r);
    if (!m) return null;
    if (m[2] === '%') out.distanceScale = Number(m[1]) / 100;
    else out.distance = Number(m[1]);
  }
  if (Number.isNaN(out.yaw) || Number.isNaN(out.polar)) return null;
  return out;
}

/** `up`: "x y z" (normalised) or an axis name (x, y, z, -x, +y, …); null when it cannot be read. */
export function parseUp(text) {
  if (!text) return null;
  const t = String(text).trim().toLowerCase();
  const axis = /^([+-]?)([xyz])$/.exec(t);
  if (axis) {
    const v = [0, 0, 0];
    v['xyz'.indexOf(axis[2])] = axis[1] === '-' ? -1 : 1;
    return v;
  }
  const v = t.split(/[\s,]+/).map(Number);
  return unit(v);
}

export class Orbit {
  /**
   * `keys`: where the R and U keys are heard (the page: window); `up`, a
   * unit vector, and `orbit` (parseOrbit's) override the archive's opening;
   * `autoRotate`: radians per second about up, paused while the user drags;
   * `wheel(event)`: whether a wheel event zooms (an embedded viewer leaves
   * the page's scrolling alone unless focused or with ctrl).
   */
  constructor(element, onChange, { keys = window, up = null, orbit = null, autoRotate = 0, wheel = () => true } = {}) {
    this.onChange = onChange;
    this.axis = 'archive';
    this.override = { up, orbit };
    this.autoRotate = autoRotate;
    this.lastTouch = -Infinity;
    this.lastSpin = null;
    this.opening = { up: null, view: null, bounds: { centre: [0, 0, 0], radius: 1 } };
    this.open();
    const pointers = new Map();
    let pinch = null;
    element.addEventListener('pointerdown', (e) => {
      this.lastTouch = performance.now();
      element.setPointerCapture(e.pointerId);
      pointers.set(e.pointerId, [e.clientX, e.clientY]);
    });
    const release = (e) => {
      pointers.delete(e.pointerId);
      pinch = null;
    };
    element.addEventListener('pointerup', release);
    element.addEventListener('pointercancel', release);
    element.addEventListener('pointermove', (e) => {
      const last = pointers.get(e.pointerId);
      if (!last) return;
      pointers.set(e.pointerId, [e.clientX, e.clientY]);
      this.lastTouch = performance.now();
      if (pointers.size === 1) {
        this.yaw -= (e.clientX - last[0]) * 0.008;
        this.pitch = Math.max(-1.5, Math.min(1.5, this.pitch + (e.clientY - last[1]) * 0.008));
      } else if (pointers.size === 2) {
        const [a, b] = [...pointers.values()];
        const d = Math.hypot(a[0] - b[0], a[1] - b[1]);
        if (pinch) this.zoom(pinch / d);
        pinch = d;
      }
      this.onChange();
    });
    element.addEventListener('wheel', (e) => {
      if (!wheel(e)) return;
      e.preventDefault();
      this.zoom(Math.exp(e.deltaY * 0.001));
      this.onChange();
    }, { passive: false });
    this.keys = (e) => {
      if (e.key === 'r' || e.key === 'R') this.open();
      else if (e.key === 'u' || e.key === 'U') this.open(AXES[(AXES.indexOf(this.axis) + 1) % AXES.length]);
      else return;
      this.onChange();
    };
    this.keyTarget = keys;
    keys.addEventListener('keydown', this.keys);
    element.style.touchAction = 'none';
  }
  detach() {
    this.keyTarget.removeEventListener('keydown', this.keys);
  }
  /** Auto-rotation's step at `now` (ms); true when the view moved. */
  spin(now) {
    const last = this.lastSpin;
    this.lastSpin = now;
    // Still for three seconds after the user's last drag, as model-viewer.
    if (!this.autoRotate || last === null || now - this.lastTouch < 3000) return false;
    this.yaw += (this.autoRotate * Math.min(now - last, 100)) / 1000;
    return true;
  }
  /** The manifest's word: `up` (a unit vector) and `default_view`. */
  setManifest(manifest) {
    this.opening.up = unit(manifest?.up);
    this.opening.view = manifest?.default_view ?? null;
  }
  /** The model's bounding sphere; opens there. */
  setBounds(bounds) {
    this.opening.bounds = bounds;
    this.open(this.axis);
  }
  /** The opening view about `axis` ('archive', 'y' or 'z'). */
  open(axis = this.axis) {
    this.axis = axis;
    const { up: archiveUp, view, bounds } = this.opening;
    const chosen = this.override.up;
    const up = axis === 'y' ? [0, 1, 0] : axis === 'z' ? [0, 0, 1] : chosen ?? archiveUp ?? unit(view?.up) ?? [0, 1, 0];
    // The frame about `up`: `a` as near the view's side as it can be.
    const side = Math.abs(up[2]) < 0.9 ? [0, 0, 1] : [0, -1, 0];
    const s = dot(side, up);
    this.up = up;
    this.a = norm([side[0] - up[0] * s, side[1] - up[1] * s, side[2] - up[2] * s]);
    this.b = cross(up, this.a);
    this.yaw = 0.6;
    this.pitch = 0.35;
    this.radius = bounds.radius;
    this.distance = 2.8 * bounds.radius;
    this.target = bounds.centre;
    this.fov = (45 * Math.PI) / 180;
    const forward = unit(view?.forward);
    const eye = view?.eye;
    if (axis === 'archive' && forward && Array.isArray(eye) && eye.every(Number.isFinite)) {
      const target = [0, 1, 2].map((i) => eye[i] + forward[i] * view.target_distance);
      const d = sub(eye, target);
      const dist = Math.hypot(...d);
      if (dist > 0) {
        const n = d.map((x) => x / dist);
        this.pitch = Math.asin(Math.max(-1, Math.min(1, dot(n, up))));
        this.yaw = Math.atan2(dot(n, this.b), dot(n, this.a));
        this.distance = dist;
        this.target = target;
        const fov = (view.fov_deg * Math.PI) / 180;
        if (fov > 0 && fov < Math.PI) this.fov = fov;
      }
    }
    const o = this.override.orbit;
    if (o) {
      if (o.yaw !== null) this.yaw += o.yaw;
      if (o.polar !== null) this.pitch = Math.max(-1.5, Math.min(1.5, Math.PI / 2 - o.polar));
      if (o.distance !== null) this.distance = o.distance;
      else if (o.distanceScale !== null) this.distance *= o.distanceScale;
      this.zoom(1);
    }
  }
  zoom(f) {
    const r = Math.max(this.radius, 1e-9);
    this.distance = Math.max(1.05 * r, Math.min(50 * r, this.distance * f));
  }
  eye() {
    const [sy, cy] = [Math.sin(this.yaw), Math.cos(this.yaw)];
    const [sp, cp] = [Math.sin(this.pitch), Math.cos(this.pitch)];
    return [0, 1, 2].map((i) => this.target[i] + (cp * (cy * this.a[i] + sy * this.b[i]) + sp * this.up[i]) * this.distance);
  }
  camera(width, height) {
    const fovX = width >= height ? 2 * Math.atan(Math.tan(0.5 * this.fov) * width / Math.max(height, 1)) : this.fov;
    return lookAt(this.eye(), this.target, this.up, fovX, Math.max(width, 1), Math.max(height, 1));
  }
}
