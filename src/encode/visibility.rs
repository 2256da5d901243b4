//! Visibility (paper §3.1, Eq. 3) and surface resampling.
//!
//! Per camera, an ID/depth buffer is ray-cast at pixel centres. Every texel
//! of every front-facing triangle is projected into the photo; it is *valid*
//! when the four pixels its bilinear sample reads all see the texel's own
//! surface (their buffered depth matches the texel's within a tolerance that
//! grows with the pixel footprint and the slant) and are fully covered
//! (alpha = 1 where the photo has alpha). K, the visible share of the
//! triangle's projected area, is the share of its (area-uniform) texels that
//! are valid. Valid texels are sampled bilinearly in linear colour.

use crate::capture::LinearImage;
use crate::model::Camera;
use crate::raycast::Bvh;
use glam::Vec3;
use half::f16;

/// Per-pixel nearest hit distance and triangle (u32::MAX where the ray misses).
pub struct DepthBuffer {
    width: u32,
    depth: Vec<f32>,
    id: Vec<u32>,
}

/// A triangle's ray-test terms that do not depend on the pixel (every ray
/// starts at the camera).
struct RayTriangle {
    e1: Vec3,
    e2: Vec3,
    s: Vec3,
    q: Vec3,
    tq: f32,
}

/// One row of pixels against one triangle: the BVH's Möller–Trumbore test
/// (`raycast`'s `intersect`), the same operations on the same values, so
/// the same bits, but evaluated for every pixel and the tests combined
/// without branches (each negated as `intersect` writes it, so a NaN goes
/// the same way), which lets the row vectorise (AVX2 where the CPU has it).
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn raster_span(tri: &RayTriangle, dirs: &[Vec3], depth: &mut [f32], id: &mut [u32], t: u32) {
    for ((d, dep), out) in dirs.iter().zip(depth.iter_mut()).zip(id.iter_mut()) {
        let p = d.cross(tri.e2);
        let det = tri.e1.dot(p);
        let inv = 1.0 / det;
        let u = tri.s.dot(p) * inv;
        let vv = d.dot(tri.q) * inv;
        let dist = tri.tq * inv;
        // `intersect`'s rejections, negated as a whole (so a NaN goes the
        // same way), then the BVH's rule: t in (0, ∞), the nearest kept.
        let parallel = det.abs() < 1e-12;
        let outside = vv < 0.0 || u + vv > 1.0;
        let hit = !parallel & (0.0..=1.0).contains(&u) & !outside & (dist > 0.0 && dist < *dep);
        if hit {
            *dep = dist;
            *out = t;
        }
    }
}

impl DepthBuffer {
    /// Casts one ray through every pixel centre.
    pub fn render(cam: &Camera, bvh: &Bvh) -> DepthBuffer {
        let (w, h) = (cam.width, cam.height);
        let origin = cam.center().as_vec3();
        let mut depth = vec![f32::INFINITY; (w * h) as usize];
        let mut id = vec![u32::MAX; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                let dir = cam.ray_dir(x as f64 + 0.5, y as f64 + 0.5).as_vec3();
                if let Some(hit) = bvh.closest(origin, dir, 0.0, f32::INFINITY) {
                    let k = (y * w + x) as usize;
                    depth[k] = hit.t;
                    id[k] = hit.triangle;
                }
            }
        }
        DepthBuffer {
            width: w,
            depth,
            id,
        }
    }

    /// The same buffer as [`render`](Self::render), triangle by triangle:
    /// each triangle's ray test runs only at the pixel centres inside its
    /// projected bounding box (grown by a pixel for rounding), instead of
    /// every ray walking the BVH. The test and the rays are the ones
    /// `render` uses, so depths are bit-identical; only the triangle named
    /// where two meet at exactly the same distance may differ, and only
    /// hit or miss is read from it. A triangle reaching behind the camera
    /// is tested at every pixel.
    pub fn rasterize(cam: &Camera, positions: &[Vec3], triangles: &[[u32; 3]]) -> DepthBuffer {
        let (w, h) = (cam.width, cam.height);
        if w == 0 || h == 0 {
            return DepthBuffer {
                width: w,
                depth: Vec::new(),
                id: Vec::new(),
            };
        }
        let origin = cam.center().as_vec3();
        let dirs: Vec<Vec3> = (0..h)
            .flat_map(|y| {
                (0..w).map(move |x| cam.ray_dir(x as f64 + 0.5, y as f64 + 0.5).as_vec3())
            })
            .collect();
        let mut depth = vec![f32::INFINITY; (w * h) as usize];
        let mut id = vec![u32::MAX; (w * h) as usize];
        for (t, tri) in triangles.iter().enumerate() {
            let v = tri.map(|i| positions[i as usize]);
            let projected: Option<Vec<_>> = v.iter().map(|p| cam.project(p.as_dvec3())).collect();
            // Pixel indices whose centre (i + 0.5) lies within [lo − 1, hi + 1].
            let span = |lo: f64, hi: f64, n: u32| {
                let a = (lo - 1.5).ceil().max(0.0);
                let b = (hi + 0.5).floor().min(n as f64 - 1.0);
                (a <= b).then_some((a as u32, b as u32))
            };
            let ((x0, x1), (y0, y1)) = match projected {
                Some(p) => {
                    let lo = p.iter().fold(glam::DVec2::INFINITY, |a, b| a.min(*b));
                    let hi = p.iter().fold(glam::DVec2::NEG_INFINITY, |a, b| a.max(*b));
                    match (span(lo.x, hi.x, w), span(lo.y, hi.y, h)) {
                        (Some(a), Some(b)) => (a, b),
                        _ => continue,
                    }
                }
                None if v.iter().all(|p| cam.to_camera(p.as_dvec3()).z <= 0.0) => continue,
                None => ((0, w.saturating_sub(1)), (0, h.saturating_sub(1))),
            };
            // The BVH's Möller–Trumbore test (`raycast`'s `intersect`) with
            // what does not depend on the pixel taken out of the loop (every
            // ray starts at the camera): the same operations on the same
            // values, so the same bits.
            let e1 = v[1] - v[0];
            let e2 = v[2] - v[0];
            let s = origin - v[0];
            let q = s.cross(e1);
            let tq = e2.dot(q);
            let tri = RayTriangle { e1, e2, s, q, tq };
            for y in y0..=y1 {
                let row = (y * w + x0) as usize..=(y * w + x1) as usize;
                raster_span(
                    &tri,
                    &dirs[row.clone()],
                    &mut depth[row.clone()],
                    &mut id[row],
                    t as u32,
                );
            }
        }
        DepthBuffer {
            width: w,
            depth,
            id,
        }
    }

    /// Buffered distance at a pixel.
    pub fn depth(&self, x: u32, y: u32) -> f32 {
        self.depth[(y * self.width + x) as usize]
    }

    /// Buffered triangle at a pixel (u32::MAX: background).
    pub fn id(&self, x: u32, y: u32) -> u32 {
        self.id[(y * self.width + x) as usize]
    }
}

/// One camera's samples of one triangle.
#[derive(Debug, Clone)]
pub struct ViewSample {
    /// Index of the camera in the capture's train list.
    pub camera: u32,
    /// Visible share of the projected area.
    pub k: f32,
    /// Linear RGB per texel (meaningful where `valid`).
    pub colour: Vec<[f16; 3]>,
    /// Validity bit per texel.
    pub valid: Vec<bool>,
    /// Per texel: not valid, but its colour interpolated from the views
    /// that see it (see `encode::sample`); empty when nothing was filled.
    pub filled: Vec<bool>,
}

impl ViewSample {
    /// Whether texel `i` has a colour: measured or filled.
    pub fn usable(&self, i: usize) -> bool {
        self.valid[i] || self.filled.get(i).copied().unwrap_or(false)
    }

    /// The colours as f32, interleaved R, G, B per texel. A slice at a
    /// time: `half` converts slices with the CPU's instructions, where a
    /// value at a time takes a feature check and a call per value (the
    /// encoder's per-value decode was 5 % of its time).
    pub fn colour_f32(&self) -> Vec<f32> {
        use half::slice::HalfFloatSliceExt;
        let flat = self.colour.as_flattened();
        let mut out = vec![0f32; flat.len()];
        flat.convert_to_f32_slice(&mut out);
        out
    }
}

/// Samples one triangle's texels (`points`, world space) in one photo.
/// Returns `None` when the triangle faces away or is entirely outside the image.
pub fn sample_triangle(
    cam: &Camera,
    cam_index: u32,
    img: &LinearImage,
    buf: &DepthBuffer,
    face_normal: Vec3,
    points: &[Vec3],
    rule: SampleRule,
) -> Option<ViewSample> {
    let c = cam.center();
    let f = cam.fx.min(cam.fy);
    let mut colour = Vec::with_capacity(points.len());
    let mut valid = Vec::with_capacity(points.len());
    let mut n_valid = 0usize;
    let mut any_in_front = false;
    for p in points {
        let pd = p.as_dvec3();
        let to_cam = c - pd;
        let dist = to_cam.length();
        let cos = (face_normal.as_dvec3().dot(to_cam) / dist.max(1e-30)).max(0.0);
        let sample = if cos <= 0.0 {
            None
        } else {
            any_in_front = true;
            cam.project(pd).and_then(|px| {
                // The depth a pixel-centre buffer can be trusted to: the
                // surface's depth change across a pixel, which grows with the slant.
                let tan = ((1.0 - cos * cos).max(0.0).sqrt() / cos).min(8.0);
                let tol = (dist / f) * (1.5 * tan + 1.0) + 1e-4 * dist;
                match rule {
                    SampleRule::Strict => sample_bilinear(img, buf, px.x, px.y, dist, tol),
                    SampleRule::Coverage => {
                        let tol = tol.max(DEPTH_TOLERANCE * dist);
                        sample_coverage(img, buf, px.x, px.y, dist, tol)
                    }
                }
            })
        };
        match sample {
            Some(rgb) => {
                n_valid += 1;
                colour.push(rgb.map(f16::from_f32));
                valid.push(true);
            }
            None => {
                colour.push([f16::ZERO; 3]);
                valid.push(false);
            }
        }
    }
    if !any_in_front || n_valid == 0 {
        return None;
    }
    Some(ViewSample {
        camera: cam_index,
        k: n_valid as f32 / points.len().max(1) as f32,
        colour,
        valid,
        filled: Vec::new(),
    })
}

/// Which photo samples of a texel count as valid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleRule {
    /// All four bilinear taps see the texel's own surface and are fully
    /// covered (alpha = 1): no silhouette pixel is ever used.
    Strict,
    /// The taps that see the texel's surface (depth within
    /// [`DEPTH_TOLERANCE`] of its distance, or the strict rule's pixel
    /// footprint where that is larger) or the background are weighted
    /// by their alpha, and the sample is valid when the covered weight
    /// exceeds [`MIN_COVERAGE`]: the colour is the alpha-weighted mean, so a
    /// silhouette pixel gives the object's own (unpremultiplied) colour.
    Coverage,
}

/// Relative depth tolerance of [`SampleRule::Coverage`]: 1 % of the
/// distance, a few pixel footprints at a capture's usual field of view, so
/// a slanted texel still matches its own surface while a surface in front
/// of it (a different part of the object) does not.
pub const DEPTH_TOLERANCE: f64 = 0.01;

/// Covered share of a bilinear sample below which it is not used: a tap
/// weight of 1e-3 is below 8-bit quantisation of the photo's alpha.
pub const MIN_COVERAGE: f32 = 1e-3;

/// The four bilinear taps (pixel x, y, weight) at continuous coordinates
/// (x, y) in pixel-centre units, inside [0, w − 1] × [0, h − 1].
fn bilinear_taps(x: f64, y: f64, w: u32, h: u32) -> [(u32, u32, f32); 4] {
    let (x0, y0) = ((x.floor() as u32).min(w - 1), (y.floor() as u32).min(h - 1));
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    [
        (x0, y0, (1.0 - fx) * (1.0 - fy)),
        (x1, y0, fx * (1.0 - fy)),
        (x0, y1, (1.0 - fx) * fy),
        (x1, y1, fx * fy),
    ]
}

/// Alpha-weighted bilinear colour (see [`SampleRule::Coverage`]).
fn sample_coverage(
    img: &LinearImage,
    buf: &DepthBuffer,
    px: f64,
    py: f64,
    dist: f64,
    tol: f64,
) -> Option<[f32; 3]> {
    if px < 0.0 || py < 0.0 || px >= img.width as f64 || py >= img.height as f64 {
        return None;
    }
    let x = (px - 0.5).clamp(0.0, (img.width - 1) as f64);
    let y = (py - 0.5).clamp(0.0, (img.height - 1) as f64);
    let (mut out, mut cover, mut own) = ([0f32; 3], 0f32, false);
    for (xx, yy, w) in bilinear_taps(x, y, img.width, img.height) {
        let hit = buf.id(xx, yy) != u32::MAX;
        let mine = hit && (buf.depth(xx, yy) as f64 - dist).abs() <= tol;
        own |= mine;
        // A tap on another surface (an occluder, or the far side) is left
        // out; a background tap counts only through the photo's own alpha.
        if (hit && !mine) || (!hit && !img.has_alpha) {
            continue;
        }
        let p = img.get(xx, yy);
        let a = if img.has_alpha { p[3] } else { 1.0 };
        for k in 0..3 {
            out[k] += w * a * p[k];
        }
        cover += w * a;
    }
    (own && cover > MIN_COVERAGE).then(|| out.map(|v| v / cover))
}

/// Bilinear colour at continuous pixel coordinates, if all four taps see
/// the same surface (depth within `tol` of `dist`) and are fully covered.
fn sample_bilinear(
    img: &LinearImage,
    buf: &DepthBuffer,
    px: f64,
    py: f64,
    dist: f64,
    tol: f64,
) -> Option<[f32; 3]> {
    let x = px - 0.5;
    let y = py - 0.5;
    if x < 0.0 || y < 0.0 || x > (img.width - 1) as f64 || y > (img.height - 1) as f64 {
        return None;
    }
    let mut out = [0f32; 3];
    for (xx, yy, w) in bilinear_taps(x, y, img.width, img.height) {
        if buf.id(xx, yy) == u32::MAX || (buf.depth(xx, yy) as f64 - dist).abs() > tol {
            return None;
        }
        let p = img.get(xx, yy);
        if img.has_alpha && p[3] < 0.999 {
            return None;
        }
        for k in 0..3 {
            out[k] += w * p[k];
        }
    }
    Some(out)
}
