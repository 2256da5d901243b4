// Orbit camera about the model's bounding sphere, as the native viewer's:
// drag (mouse, one finger) orbits, wheel or pinch zooms, R resets, U swaps
// the up axis (captures differ: +Y or +Z).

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

export class Orbit {
  constructor(element, onChange) {
    this.onChange = onChange;
    this.zUp = false;
    this.reset();
    const pointers = new Map();
    let pinch = null;
    element.addEventListener('pointerdown', (e) => {
      element.setPointerCapture(e.pointerId);
      pointers.set(e.pointerId, [e.clientX, e.clientY]);
    });
    const up = (e) => {
      pointers.delete(e.pointerId);
      pinch = null;
    };
    element.addEventListener('pointerup', up);
    element.addEventListener('pointercancel', up);
    element.addEventListener('pointermove', (e) => {
      const last = pointers.get(e.pointerId);
      if (!last) return;
      pointers.set(e.pointerId, [e.clientX, e.clientY]);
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
      e.preventDefault();
      this.zoom(Math.exp(e.deltaY * 0.001));
      this.onChange();
    }, { passive: false });
    window.addEventListener('keydown', (e) => {
      if (e.key === 'r' || e.key === 'R') this.reset();
      else if (e.key === 'u' || e.key === 'U') this.zUp = !this.zUp;
      else return;
      this.onChange();
    });
    element.style.touchAction = 'none';
  }
  reset() {
    this.yaw = 0.6;
    this.pitch = 0.35;
    this.distance = 2.8;
  }
  zoom(f) {
    this.distance = Math.max(1.05, Math.min(20, this.distance * f));
  }
  camera(bounds, width, height) {
    const { centre: c, radius: r } = bounds;
    const [sy, cy] = [Math.sin(this.yaw), Math.cos(this.yaw)];
    const [sp, cp] = [Math.sin(this.pitch), Math.cos(this.pitch)];
    const dir = this.zUp ? [cp * sy, -cp * cy, sp] : [cp * sy, sp, cp * cy];
    const up = this.zUp ? [0, 0, 1] : [0, 1, 0];
    const eye = [0, 1, 2].map((i) => c[i] + dir[i] * this.distance * r);
    // 45° across the narrower side.
    const fov = (45 * Math.PI) / 180;
    const fovX = width >= height ? 2 * Math.atan(Math.tan(0.5 * fov) * width / Math.max(height, 1)) : fov;
    return lookAt(eye, c, up, fovX, Math.max(width, 1), Math.max(height, 1));
  }
}
