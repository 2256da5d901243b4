//! Pose refinement: each training camera moved so that the mesh's outline,
//! seen from it, lies on its photo's alpha mask.
//!
//! A calibration error of a pixel smears every texel's samples by a pixel
//! and ghosts highlights; the mask is the one cue every capture of ours
//! has. Per photo: the signed distance to the mask's 0.5 contour (sub-pixel
//! from the alpha where the contour crosses a pixel), the mesh's outline
//! points (contour edges whose one side is background in a render of the
//! mesh), and Gauss–Newton steps on the camera's rotation and shift (in its
//! own frame) that pull the projected outline onto the contour, with
//! Huber weights against a mask's local errors and a little damping where
//! the outline says nothing (a round object's roll). A step is kept only
//! when it lowers the outline's distance to the contour, and the whole move
//! is shrunk where the distance it removes is within the mask's own
//! disagreement with the mesh.

use super::visibility::DepthBuffer;
use crate::capture::{EdgeTable, LinearImage, Mesh};
use crate::model::Camera;
use glam::{DMat3, DVec2, DVec3};

/// Gauss–Newton iterations per photo: the outline is re-found after each.
const ITERATIONS: usize = 8;
/// Residuals beyond this (pixels) weigh as Huber's rule says: a mask's
/// shadow or a missing handle pulls no harder than this.
const HUBER_PX: f64 = 1.0;
/// A step that lowers the outline's RMS distance by less than this (pixels)
/// is the last.
const CONVERGED_PX: f64 = 0.01;
/// Fewer outline points than this (an object under some 50 pixels across)
/// place the outline only to the precision of the mask's few partial
/// pixels: the fit would move a right pose by noise (measured on a 48 × 40
/// torus: 0.2 px RMS, −0.3 dB), so such a photo keeps its pose.
const MIN_POINTS: usize = 150;
/// Outline points per pixel of projected edge.
const POINTS_PER_PX: f64 = 1.0;

/// One camera's refinement.
#[derive(Debug, Clone)]
pub struct PoseFit {
    /// The refined camera.
    pub camera: Camera,
    /// RMS outline distance to the mask before and after, in pixels.
    pub before_px: f64,
    /// After the refinement.
    pub after_px: f64,
}

/// Squared Euclidean distance transform in one dimension (Felzenszwalb and
/// Huttenlocher): `f` holds 0 at sites and `FAR` elsewhere.
fn edt_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let parabola = |p: usize| {
            ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64))
        };
        let mut s = parabola(v[k]);
        // z[0] is −∞ and s finite, so k stops at 0.
        while s <= z[k] {
            k -= 1;
            s = parabola(v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - v[k] as f64;
        *o = d * d + f[v[k]];
    }
}

/// Distance (pixels) from every pixel centre to the nearest pixel where
/// `site` holds.
fn distance(w: usize, h: usize, site: &[bool]) -> Vec<f64> {
    // Beyond any squared distance in an image, small enough that sums with
    // it keep a pixel's precision.
    const FAR: f64 = 1e12;
    let mut g: Vec<f64> = site.iter().map(|&s| if s { 0.0 } else { FAR }).collect();
    let n = w.max(h);
    let (mut f, mut out) = (vec![0.0; n], vec![0.0; n]);
    let (mut v, mut z) = (vec![0usize; n], vec![0.0; n + 1]);
    for x in 0..w {
        for y in 0..h {
            f[y] = g[y * w + x];
        }
        edt_1d(&f[..h], &mut out[..h], &mut v, &mut z);
        for y in 0..h {
            g[y * w + x] = out[y];
        }
    }
    for y in 0..h {
        f[..w].copy_from_slice(&g[y * w..(y + 1) * w]);
        edt_1d(&f[..w], &mut out[..w], &mut v, &mut z);
        g[y * w..(y + 1) * w].copy_from_slice(&out[..w]);
    }
    g.iter().map(|&d| d.sqrt()).collect()
}

/// Signed distance to the mask's 0.5 contour (positive outside), per pixel.
pub(super) struct Contour {
    w: usize,
    h: usize,
    d: Vec<f32>,
}

impl Contour {
    pub(super) fn new(img: &LinearImage) -> Contour {
        let (w, h) = (img.width as usize, img.height as usize);
        let inside: Vec<bool> = img.pixels.iter().map(|p| p[3] >= 0.5).collect();
        let outside: Vec<bool> = inside.iter().map(|&i| !i).collect();
        let to_inside = distance(w, h, &inside);
        let to_outside = distance(w, h, &outside);
        let d = img
            .pixels
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let a = p[3];
                if a > 0.0 && a < 1.0 {
                    // An edge through the pixel: its coverage places it.
                    0.5 - a
                } else if inside[i] {
                    -(to_outside[i] as f32 - 0.5)
                } else {
                    to_inside[i] as f32 - 0.5
                }
            })
            .collect();
        Contour { w, h, d }
    }

    /// Bilinear signed distance at image point `p` (pixel centres at +0.5),
    /// and its gradient.
    pub(super) fn at(&self, p: DVec2) -> Option<(f64, DVec2)> {
        let x = p.x - 0.5;
        let y = p.y - 0.5;
        if !(x >= 0.0 && y >= 0.0 && x < (self.w - 1) as f64 && y < (self.h - 1) as f64) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let g = |xx: usize, yy: usize| self.d[yy * self.w + xx] as f64;
        let (a, b, c, d) = (g(x0, y0), g(x0 + 1, y0), g(x0, y0 + 1), g(x0 + 1, y0 + 1));
        let v =
            a * (1.0 - fx) * (1.0 - fy) + b * fx * (1.0 - fy) + c * (1.0 - fx) * fy + d * fx * fy;
        let gx = (b - a) * (1.0 - fy) + (d - c) * fy;
        let gy = (c - a) * (1.0 - fx) + (d - b) * fx;
        Some((v, DVec2::new(gx, gy)))
    }
}

/// The camera moved by rotation ω and shift τ in its own frame.
fn moved(cam: &Camera, delta: &[f64; 6]) -> Camera {
    let omega = DVec3::new(delta[0], delta[1], delta[2]);
    let angle = omega.length();
    let r = if angle > 0.0 {
        DMat3::from_axis_angle(omega / angle, angle)
    } else {
        DMat3::IDENTITY
    };
    let mut out = cam.clone();
    out.rotation = r * cam.rotation;
    out.translation = r * cam.translation + DVec3::new(delta[3], delta[4], delta[5]);
    out
}

/// World points on the mesh's outline as `cam` sees it: contour edges (one
/// face toward the camera, one away, or a border) sampled about a pixel
/// apart, kept where the render shows background on exactly one side.
fn outline(cam: &Camera, mesh: &Mesh, edges: &EdgeTable, buf: &DepthBuffer) -> Vec<DVec3> {
    outline_points(cam, mesh, edges, buf)
        .into_iter()
        .map(|o| o.point)
        .collect()
}

/// A point of the mesh's outline: on edge `edge`, at `s` along it from its
/// first vertex to its second.
pub(super) struct OutlinePoint {
    pub(super) edge: u32,
    pub(super) s: f64,
    pub(super) point: DVec3,
}

/// The outline points of [`outline`], with the edge each lies on.
pub(super) fn outline_points(
    cam: &Camera,
    mesh: &Mesh,
    edges: &EdgeTable,
    buf: &DepthBuffer,
) -> Vec<OutlinePoint> {
    let c = cam.center();
    let facing = |t: u32| {
        let [a, b, d] = mesh.triangles[t as usize].map(|v| mesh.positions[v as usize].as_dvec3());
        (b - a).cross(d - a).dot(c - a) > 0.0
    };
    let (w, h) = (cam.width as i64, cam.height as i64);
    let background = |p: DVec2| {
        let (x, y) = (p.x.floor() as i64, p.y.floor() as i64);
        x < 0 || y < 0 || x >= w || y >= h || buf.id(x as u32, y as u32) == u32::MAX
    };
    let mut out = Vec::new();
    for e in 0..edges.len() {
        let inc = edges.incident(e);
        let contour = match inc {
            [_] => true,
            [a, b] => facing(*a) != facing(*b),
            _ => false,
        };
        if !contour {
            continue;
        }
        let [va, vb] = edges.vertices[e];
        let (pa, pb) = (
            mesh.positions[va as usize].as_dvec3(),
            mesh.positions[vb as usize].as_dvec3(),
        );
        let (Some(qa), Some(qb)) = (cam.project(pa), cam.project(pb)) else {
            continue;
        };
        let len = (qb - qa).length();
        let n = ((len * POINTS_PER_PX).ceil() as usize).max(1);
        let side = (qb - qa).perp().normalize_or_zero() * 1.5;
        if side == DVec2::ZERO {
            continue;
        }
        for i in 0..n {
            let s = (i as f64 + 0.5) / n as f64;
            let q = qa + (qb - qa) * s;
            // Near the image's border the mask may be cut off by the frame.
            let margin = 2.0;
            if q.x < margin || q.y < margin || q.x > w as f64 - margin || q.y > h as f64 - margin {
                continue;
            }
            if background(q + side) != background(q - side) {
                out.push(OutlinePoint {
                    edge: e as u32,
                    s,
                    point: pa + (pb - pa) * s,
                });
            }
        }
    }
    out
}

/// RMS of the residuals (pixels) of the outline points under `cam`.
fn rms(cam: &Camera, contour: &Contour, points: &[DVec3]) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for p in points {
        if let Some((d, _)) = cam.project(*p).and_then(|q| contour.at(q)) {
            s += d * d;
            n += 1;
        }
    }
    (n > 0).then(|| (s / n as f64).sqrt())
}

/// Refines one training camera against its photo's mask.
pub fn refine(cam: &Camera, img: &LinearImage, mesh: &Mesh, edges: &EdgeTable) -> PoseFit {
    if !img.has_alpha {
        // No mask, no outline to fit.
        return PoseFit {
            camera: cam.clone(),
            before_px: 0.0,
            after_px: 0.0,
        };
    }
    let contour = Contour::new(img);
    let centre = mesh.bounds().center().as_dvec3();
    let f = 0.5 * (cam.fx + cam.fy);
    let dist = cam.to_camera(centre).z.abs().max(1e-9);
    // Steps in pixel-equivalent units: a rotation of 1/f or a shift of
    // dist/f moves the object's image by about a pixel.
    let scale = [1.0 / f, 1.0 / f, 1.0 / f, dist / f, dist / f, dist / f];
    let mut best = cam.clone();
    let mut first: Option<f64> = None;
    let mut last = f64::INFINITY;
    for _ in 0..ITERATIONS {
        let buf = DepthBuffer::rasterize(&best, &mesh.positions, &mesh.triangles);
        let pts = outline(&best, mesh, edges, &buf);
        let Some(now) = rms(&best, &contour, &pts) else {
            break;
        };
        if first.is_none() {
            first = Some(now);
        }
        last = last.min(now);
        if pts.len() < MIN_POINTS {
            break;
        }
        // Normal equations of the Huber-weighted residuals.
        let mut jtj = [[0f64; 6]; 6];
        let mut jtr = [0f64; 6];
        let eps = 1e-3;
        for p in &pts {
            let Some(q0) = best.project(*p) else { continue };
            let Some((r, grad)) = contour.at(q0) else {
                continue;
            };
            let mut j = [0f64; 6];
            for (k, jk) in j.iter_mut().enumerate() {
                let mut d = [0f64; 6];
                d[k] = eps * scale[k];
                let Some(q) = moved(&best, &d).project(*p) else {
                    continue;
                };
                *jk = grad.dot(q - q0) / eps;
            }
            let wgt = if r.abs() <= HUBER_PX {
                1.0
            } else {
                HUBER_PX / r.abs()
            };
            for a in 0..6 {
                jtr[a] += wgt * j[a] * r;
                for b in 0..6 {
                    jtj[a][b] += wgt * j[a] * j[b];
                }
            }
        }
        // Damping: a thousandth of the mean curvature, and a floor.
        let tr = (0..6).map(|a| jtj[a][a]).sum::<f64>() / 6.0;
        let mut m = nalgebra::Matrix6::<f64>::zeros();
        let mut v = nalgebra::Vector6::<f64>::zeros();
        for a in 0..6 {
            for b in 0..6 {
                m[(a, b)] = jtj[a][b];
            }
            m[(a, a)] += 1e-3 * tr + 1e-9;
            v[a] = -jtr[a];
        }
        let Some(step) = m.cholesky().map(|c| c.solve(&v)) else {
            break;
        };
        let delta: [f64; 6] = std::array::from_fn(|k| step[k] * scale[k]);
        let next = moved(&best, &delta);
        // Kept only if the same points sit closer to the contour; a step
        // that gains under a hundredth of a pixel ends the search (the
        // outline is then where the mask puts it, to its own precision).
        match rms(&next, &contour, &pts) {
            Some(r) if r < now => {
                best = next;
                if now - r < CONVERGED_PX {
                    break;
                }
            }
            _ => break,
        }
    }
    let outline_rms = |c: &Camera| {
        let buf = DepthBuffer::rasterize(c, &mesh.positions, &mesh.triangles);
        rms(c, &contour, &outline(c, mesh, edges, &buf))
    };
    let after = outline_rms(&best).unwrap_or(last);
    let before = first.unwrap_or(after);
    if after.partial_cmp(&before) != Some(std::cmp::Ordering::Less) {
        return PoseFit {
            camera: cam.clone(),
            before_px: before,
            after_px: before,
        };
    }
    // What is left at the best pose is the mask's own disagreement with the
    // mesh (anti-aliasing, a mesh that only approximates the object): a
    // photo whose outline started no farther than that had no error to
    // find. The move is shrunk by the share of the start's distance that
    // the floor does not explain (a Wiener gain), so a calibrated photo
    // barely moves and a pixel's error is nearly all undone.
    let gain = (1.0 - (after * after) / (before * before)).clamp(0.0, 1.0);
    let r_delta = best.rotation * cam.rotation.transpose();
    let (axis, angle) = glam::DQuat::from_mat3(&r_delta).to_axis_angle();
    let shift = best.translation - r_delta * cam.translation;
    let omega = axis * angle * gain;
    let delta = [omega.x, omega.y, omega.z, 0.0, 0.0, 0.0];
    let mut camera = moved(cam, &delta);
    camera.translation += shift * gain;
    let after = outline_rms(&camera).unwrap_or(after);
    PoseFit {
        camera,
        before_px: before,
        after_px: after,
    }
}
