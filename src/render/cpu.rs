//! The CPU reference renderer of the paper's Eq. 8: a pixel's colour is the
//! sum, over its triangle's three partition elements, of each element's light
//! field at the pixel's texel position and at the eye direction expressed in
//! that element's frame (computed per vertex and interpolated, as a GPU does).

use crate::model::{Camera, Geometry, LightField, texel_taps, view_coords};
use crate::raycast::Bvh;
use glam::Vec3;
use rayon::prelude::*;

/// What one pixel needs, found once per view and reused for every light field.
#[derive(Debug, Clone)]
pub struct Fragment {
    /// Pixel index (row-major).
    pub pixel: u32,
    /// The triangle hit.
    pub triangle: u32,
    /// Barycentrics (b1, b2) of the hit.
    pub b: (f32, f32),
    /// Per slot: view-map coordinates, interpolated from the vertices.
    pub view: [(f32, f32); 3],
}

/// The fragments of one view (pixel centres that hit the mesh).
pub struct GBuffer {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Fragments, in pixel order.
    pub fragments: Vec<Fragment>,
}

impl GBuffer {
    /// Casts one ray per pixel centre.
    pub fn new(geom: &Geometry, bvh: &Bvh, cam: &Camera) -> GBuffer {
        let origin = cam.center().as_vec3();
        let (w, h) = (cam.width, cam.height);
        let fragments = (0..h)
            .into_par_iter()
            .flat_map_iter(|y| {
                (0..w).filter_map(move |x| {
                    let dir = cam.ray_dir(x as f64 + 0.5, y as f64 + 0.5).as_vec3();
                    let hit = bvh.closest(origin, dir, 0.0, f32::INFINITY)?;
                    let t = hit.triangle as usize;
                    let tri = geom.triangles[t];
                    let b = [1.0 - hit.u - hit.v, hit.u, hit.v];
                    let corners: [Vec3; 3] = tri.map(|v| geom.positions[v as usize]);
                    let mut view = [(0.0, 0.0); 3];
                    for (k, vk) in view.iter_mut().enumerate() {
                        let e = geom.triangle_elements[t][k];
                        if e == u32::MAX {
                            continue;
                        }
                        let frame = &geom.elements[e as usize].frame;
                        let (mut x, mut y) = (0.0, 0.0);
                        for (c, &p) in corners.iter().enumerate() {
                            let d = (origin - p).normalize_or_zero();
                            let (vx, vy) = view_coords(frame, d);
                            x += b[c] * vx;
                            y += b[c] * vy;
                        }
                        *vk = (x, y);
                    }
                    Some(Fragment {
                        pixel: y * w + x,
                        triangle: hit.triangle,
                        b: (hit.u, hit.v),
                        view,
                    })
                })
            })
            .collect();
        GBuffer {
            width: w,
            height: h,
            fragments,
        }
    }

    /// Shades every fragment: linear RGB per pixel, `None` where no surface is.
    pub fn shade(&self, geom: &Geometry, field: &impl LightField) -> Vec<Option<[f32; 3]>> {
        let mut out = vec![None; (self.width * self.height) as usize];
        let colours: Vec<(u32, [f32; 3])> = self
            .fragments
            .par_iter()
            .map(|f| (f.pixel, shade_fragment(geom, field, f)))
            .collect();
        for (p, c) in colours {
            out[p as usize] = Some(c);
        }
        out
    }
}

impl GBuffer {
    /// The coarse level: each pixel its triangle's vertex colours,
    /// interpolated by the hit's barycentrics (linear RGB).
    pub fn shade_coarse(&self, geom: &Geometry, coarse: &[[f32; 3]]) -> Vec<Option<[f32; 3]>> {
        let mut out = vec![None; (self.width * self.height) as usize];
        for f in &self.fragments {
            let tri = geom.triangles[f.triangle as usize];
            let b = [1.0 - f.b.0 - f.b.1, f.b.0, f.b.1];
            let mut c = [0f32; 3];
            for (k, &v) in tri.iter().enumerate() {
                let col = coarse.get(v as usize).copied().unwrap_or([0.0; 3]);
                for ch in 0..3 {
                    c[ch] += b[k] * col[ch];
                }
            }
            out[f.pixel as usize] = Some(c);
        }
        out
    }
}

/// Eq. 8 at one fragment.
pub fn shade_fragment(geom: &Geometry, field: &impl LightField, f: &Fragment) -> [f32; 3] {
    let t = f.triangle as usize;
    let s = geom.texels_per_side(t);
    let taps = texel_taps(s, f.b.0, f.b.1);
    let mut rgb = [0f32; 3];
    for k in 0..3 {
        let e = geom.triangle_elements[t][k];
        // A slot without an element, or one repeating an earlier slot's
        // element (degenerate triangles), adds nothing new.
        if e == u32::MAX || (0..k).any(|j| geom.triangle_elements[t][j] == e) {
            continue;
        }
        let slot = geom.triangle_slots[t][k] as usize;
        let c = field.eval(e as usize, slot, t, &taps, f.view[k]);
        for ch in 0..3 {
            rgb[ch] += c[ch];
        }
    }
    rgb
}

/// Renders a view: linear RGB per pixel, `None` where no surface is.
pub fn render(
    geom: &Geometry,
    bvh: &Bvh,
    field: &impl LightField,
    cam: &Camera,
) -> Vec<Option<[f32; 3]>> {
    GBuffer::new(geom, bvh, cam).shade(geom, field)
}

/// The sphere (centre, radius) around the bounding box of a geometry's
/// vertices; the unit sphere at the origin for an empty model or non-finite
/// bounds (from extreme coordinates).
pub fn bounding_sphere(geom: &Geometry) -> (glam::DVec3, f64) {
    let (mut lo, mut hi) = (glam::DVec3::INFINITY, glam::DVec3::NEG_INFINITY);
    for p in &geom.positions {
        lo = lo.min(p.as_dvec3());
        hi = hi.max(p.as_dvec3());
    }
    if lo.is_finite() && hi.is_finite() && (hi - lo).is_finite() {
        (0.5 * (lo + hi), (0.5 * (hi - lo).length()).max(1e-6))
    } else {
        (glam::DVec3::ZERO, 1.0)
    }
}

/// A camera that sees the whole model from outside its bounding box (on its
/// +z side, 60° field of view): for previews, fuzzing and tests that need a
/// view of an archive without a capture. An empty model gets a camera at
/// the origin's +z side; non-finite bounds (from extreme coordinates) fall
/// back to the same.
pub fn overview_camera(geom: &Geometry, width: u32, height: u32) -> Camera {
    let (centre, radius) = bounding_sphere(geom);
    let eye = centre + glam::DVec3::Z * (2.5 * radius);
    Camera::look_at(
        "overview".into(),
        std::path::PathBuf::new(),
        eye,
        centre,
        glam::DVec3::Y,
        60f64.to_radians(),
        width.max(1),
        height.max(1),
    )
}
