//! Baselines users know, rendered for the same test views: a view-independent
//! texture (per texel, the median over the photos that see it; its bytes are
//! one 8-bit RGB texture) and unstructured lumigraph rendering (Buehler et
//! al. 2001: the k photos nearest in angle that see the point, blended with
//! ULR's angular weights; its bytes are the photos' own), and the same
//! lumigraph of the photos as the encoder resampled them onto the texels
//! (what any representation on this lattice could reach, views kept as
//! taken).

use crate::capture::Photo;
use crate::capture::{Capture, CaptureError, LinearImage};
use crate::model::Camera;
use crate::model::{Geometry, texel_taps};
use crate::raycast::Bvh;
use crate::render::GBuffer;
use glam::{DVec3, Vec3};
use half::f16;
use rayon::prelude::*;

/// Renders a view from per-triangle texel colours (bilinear in each triangle's grid).
pub fn render_texture(
    gb: &GBuffer,
    geom: &Geometry,
    texels: &[Vec<[f32; 3]>],
) -> Vec<Option<[f32; 3]>> {
    let mut out = vec![None; (gb.width * gb.height) as usize];
    for f in &gb.fragments {
        let t = f.triangle as usize;
        let mut c = [0f32; 3];
        for (i, w) in texel_taps(geom.texels_per_side(t), f.b.0, f.b.1) {
            for ch in 0..3 {
                c[ch] += w * texels[t][i as usize][ch];
            }
        }
        out[f.pixel as usize] = Some(c);
    }
    out
}

/// Renders a view by ULR's rule from the photos' samples on each
/// triangle's texels (`Sampled`, before any view resampling or factoring):
/// at each surface point the k + 1 cameras nearest in angle among those
/// whose measured samples (not the filled ones) cover its four texel taps, ULR's weights, each camera's
/// colour bilinear in its own samples. Against [`Lumigraph::render`] of
/// the same photos it measures what the texel lattice loses; against the
/// unfactored field what the view grid and its blending lose.
pub fn render_texel_lumigraph(
    gb: &GBuffer,
    geom: &Geometry,
    sampled: &crate::encode::Sampled,
    k: usize,
    eye: DVec3,
) -> Vec<Option<[f32; 3]>> {
    // The cameras the samples were taken with (refined, where they were).
    let cams = &sampled.train;
    let colours: Vec<(u32, Option<[f32; 3]>)> = gb
        .fragments
        .par_iter()
        .map(|f| {
            let t = f.triangle as usize;
            let tri = geom.triangles[t];
            let [a, b, c] = tri.map(|v| geom.positions[v as usize]);
            let xd = (a * (1.0 - f.b.0 - f.b.1) + b * f.b.0 + c * f.b.1).as_dvec3();
            let to_eye = (eye - xd).normalize();
            let taps = texel_taps(geom.texels_per_side(t), f.b.0, f.b.1);
            let mut chosen: Vec<(f64, usize)> = sampled
                .view_samples(t)
                .iter()
                .enumerate()
                .filter(|(_, s)| taps.iter().all(|&(i, w)| w == 0.0 || s.valid[i as usize]))
                .map(|(j, s)| {
                    let to = (cams[s.camera as usize].center() - xd).normalize();
                    (to.dot(to_eye).clamp(-1.0, 1.0).acos(), j)
                })
                .collect();
            chosen.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
            chosen.truncate(k + 1);
            if chosen.is_empty() {
                return (f.pixel, None);
            }
            let colour = |j: usize| {
                let s = &sampled.view_samples(t)[j];
                let mut c = [0f32; 3];
                for &(i, w) in &taps {
                    let v = s.colour[i as usize];
                    for ch in 0..3 {
                        c[ch] += w * v[ch].to_f32();
                    }
                }
                c
            };
            (f.pixel, Some(ulr_blend(&chosen, k, colour)))
        })
        .collect();
    scatter(gb, colours)
}

/// ULR's blend of the cameras `chosen` (angle to the eye and what to look
/// up, nearest first, at most k + 1 of them): the k nearest weighted by
/// (1 − θ/θ_{k+1}) / θ, normalised; the nearest alone if every weight is 0.
fn ulr_blend<T: Copy>(chosen: &[(f64, T)], k: usize, colour: impl Fn(T) -> [f32; 3]) -> [f32; 3] {
    let thresh = if chosen.len() > k {
        chosen[k].0
    } else {
        chosen.last().map(|c| c.0 * 1.0001 + 1e-9).unwrap_or(1.0)
    };
    let (mut col, mut wsum) = ([0f32; 3], 0f64);
    for &(theta, j) in chosen.iter().take(k) {
        let w = (1.0 - theta / thresh).max(0.0) / theta.max(1e-6);
        let s = colour(j);
        for ch in 0..3 {
            col[ch] += (w as f32) * s[ch];
        }
        wsum += w;
    }
    if wsum <= 0.0 {
        return colour(chosen[0].1);
    }
    col.map(|v| v / wsum as f32)
}

/// Per-pixel colours into a frame.
fn scatter(gb: &GBuffer, colours: Vec<(u32, Option<[f32; 3]>)>) -> Vec<Option<[f32; 3]>> {
    let mut out = vec![None; (gb.width * gb.height) as usize];
    for (p, c) in colours {
        out[p as usize] = c;
    }
    out
}

/// The training photos held compactly (linear RGB as f16), for ULR.
pub struct Lumigraph<'a> {
    cams: &'a [Camera],
    photos: Vec<Vec<[f16; 3]>>,
    /// Photos blended per pixel (ULR's k).
    pub k: usize,
}

impl<'a> Lumigraph<'a> {
    /// Decodes every training photo once.
    pub fn new(capture: &'a Capture, k: usize) -> Result<Lumigraph<'a>, CaptureError> {
        let photos = capture
            .train
            .par_iter()
            .map(|c| c.load_image())
            .collect::<Result<Vec<_>, CaptureError>>()?;
        Ok(Self::from_photos(&capture.train, &photos, k))
    }

    /// From photos already decoded (e.g. through an image codec), one per
    /// camera of `cams`, in its order.
    pub fn from_photos(cams: &'a [Camera], photos: &[LinearImage], k: usize) -> Lumigraph<'a> {
        let photos = photos
            .iter()
            .map(|p| {
                p.pixels
                    .iter()
                    .map(|p| [p[0], p[1], p[2]].map(f16::from_f32))
                    .collect()
            })
            .collect();
        Lumigraph {
            cams,
            photos,
            k: k.max(1),
        }
    }

    fn sample(&self, i: usize, px: glam::DVec2) -> [f32; 3] {
        let cam = &self.cams[i];
        let (w, h) = (cam.width, cam.height);
        let x = (px.x - 0.5).clamp(0.0, (w - 1) as f64);
        let y = (px.y - 0.5).clamp(0.0, (h - 1) as f64);
        let (x0, y0) = (x.floor() as u32, y.floor() as u32);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let p = &self.photos[i];
        let at = |x: u32, y: u32| p[(y * w + x) as usize].map(f16::to_f32);
        let mut c = [0f32; 3];
        for (q, wt) in [
            (at(x0, y0), (1.0 - fx) * (1.0 - fy)),
            (at(x1, y0), fx * (1.0 - fy)),
            (at(x0, y1), (1.0 - fx) * fy),
            (at(x1, y1), fx * fy),
        ] {
            for ch in 0..3 {
                c[ch] += wt * q[ch];
            }
        }
        c
    }

    /// Renders a view: at each surface point, the k + 1 photos nearest in
    /// angle among those that see it; weights (1 − θ/θ_{k+1}) / θ, normalised.
    pub fn render(
        &self,
        gb: &GBuffer,
        geom: &Geometry,
        bvh: &Bvh,
        cam: &Camera,
    ) -> Vec<Option<[f32; 3]>> {
        let eye = cam.center();
        let bb_diag = {
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for p in &geom.positions {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
            (hi - lo).length().max(1e-6)
        };
        let centres: Vec<DVec3> = self.cams.iter().map(Camera::center).collect();
        let colours: Vec<(u32, Option<[f32; 3]>)> = gb
            .fragments
            .par_iter()
            .map(|f| {
                let tri = geom.triangles[f.triangle as usize];
                let [a, b, c] = tri.map(|v| geom.positions[v as usize]);
                let x = a * (1.0 - f.b.0 - f.b.1) + b * f.b.0 + c * f.b.1;
                let mut n = (b - a).cross(c - a).normalize_or_zero();
                let xd = x.as_dvec3();
                let to_eye = (eye - xd).normalize();
                if n.as_dvec3().dot(to_eye) < 0.0 {
                    n = -n;
                }
                let mut order: Vec<(f64, usize)> = centres
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| n.as_dvec3().dot(**c - xd) > 0.0)
                    .map(|(i, c)| ((*c - xd).normalize().dot(to_eye).clamp(-1.0, 1.0).acos(), i))
                    .collect();
                order.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
                let mut chosen: Vec<(f64, (usize, glam::DVec2))> = Vec::with_capacity(self.k + 1);
                for &(theta, i) in &order {
                    let cam_i = &self.cams[i];
                    let Some(px) = cam_i.project(xd) else {
                        continue;
                    };
                    if !cam_i.in_image(px) {
                        continue;
                    }
                    let to = (centres[i] - xd).as_vec3();
                    let dist = to.length();
                    if bvh.occluded(
                        x + n * (1e-4 * bb_diag),
                        to / dist,
                        0.0,
                        dist * (1.0 - 1e-5),
                    ) {
                        continue;
                    }
                    chosen.push((theta, (i, px)));
                    if chosen.len() > self.k {
                        break;
                    }
                }
                if chosen.is_empty() {
                    return (f.pixel, None);
                }
                let colour = ulr_blend(&chosen, self.k, |(i, px)| self.sample(i, px));
                (f.pixel, Some(colour))
            })
            .collect();
        scatter(gb, colours)
    }
}
