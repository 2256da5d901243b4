//! View resampling of one element (paper §3.1, Eq. 4–5, Fig. 3): its
//! full-visible views, then part-visible ones that Eq. 5 finds carry
//! something new, blended onto the regular view grid.

use super::ViewOptions;
use super::views::{Blend, ViewSet};
use super::visibility::ViewSample;
use crate::model::{Element, disc_cells, disc_sources, rgb_to_ycrcb};
use half::f16;

/// An element's view resampling: per view cell its blend, the element's
/// mean Y over its chosen views' valid texels (NaN when none sees it), and
/// the part-visible views tried and added by Eq. 5.
pub(super) struct ResampledViews {
    pub(super) blends: Vec<Blend>,
    /// Per disc cell: whether it lies in the hull of the chosen views.
    pub(super) hull: Vec<bool>,
    pub(super) mean_y: f32,
    pub(super) part_tried: usize,
    pub(super) part_added: usize,
}

/// One view of an element: its camera, projected position, best K, and
/// whether it is full-visible to any of the element's triangles.
pub(super) struct ElementView {
    pub(super) camera: u32,
    pub(super) pos: [f64; 2],
    pub(super) k: f32,
    pub(super) full: bool,
}

/// Chooses an element's views (full-visible ones, then part-visible ones
/// that pass Eq. 5) and blends them onto the grid. Returns the blends, the
/// element's mean Y over its chosen views' valid texels, and the part-visible
/// views tried and added.
pub(super) fn resample_views(
    el: &Element,
    samples: &[Vec<ViewSample>],
    cams: &[crate::model::Camera],
    opts: &ViewOptions,
) -> ResampledViews {
    let [fx, fy, fz] = el.frame;
    let mut views: Vec<ElementView> = Vec::new();
    for &t in &el.triangles {
        for s in &samples[t as usize] {
            let d = (cams[s.camera as usize].center().as_vec3() - el.centre).normalize_or_zero();
            // Back-facing in the element's frame: not part of its light field.
            if d.dot(fz) <= 0.0 {
                continue;
            }
            let full = s.k > opts.k_full;
            match views.iter_mut().find(|v| v.camera == s.camera) {
                Some(v) => {
                    v.k = v.k.max(s.k);
                    v.full |= full;
                }
                None => views.push(ElementView {
                    camera: s.camera,
                    pos: [
                        ((d.dot(fx) + 1.0) * 0.5) as f64,
                        ((d.dot(fy) + 1.0) * 0.5) as f64,
                    ],
                    k: s.k,
                    full,
                }),
            }
        }
    }
    views.sort_by_key(|v| v.camera);
    let mut set = ViewSet::new();
    let mut chosen: Vec<u32> = Vec::new();
    for v in views.iter().filter(|v| v.full) {
        if set.add(v.camera, v.pos) {
            chosen.push(v.camera);
        }
    }
    // Part-visible views in decreasing K (ties by camera, for determinism).
    let mut part: Vec<&ElementView> = views.iter().filter(|v| !v.full).collect();
    part.sort_by(|a, b| b.k.total_cmp(&a.k).then(a.camera.cmp(&b.camera)));
    let (mut tried, mut added) = (0, 0);
    for p in part {
        tried += 1;
        let error = if set.is_empty() {
            f32::INFINITY
        } else {
            prediction_error(el, samples, &set.blend(p.pos), p.camera)
        };
        if error > opts.part_threshold && set.add(p.camera, p.pos) {
            chosen.push(p.camera);
            added += 1;
        }
    }
    // The disc cells are the ones stored; every other cell repeats its
    // nearest disc cell, as a reader fills it.
    let n = opts.res;
    // One location per cell gives its blend and whether the views' hull
    // covers it.
    let (disc, hull): (Vec<Blend>, Vec<bool>) = disc_cells(n)
        .into_iter()
        .map(|c| {
            let (i, j) = (c % n, c / n);
            set.blend_covered([(i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64])
        })
        .unzip();
    let blends = disc_sources(n)
        .into_iter()
        .map(|k| disc[k as usize].clone())
        .collect();
    // Mean luminance over the chosen views' valid texels.
    let (mut sum, mut cnt) = (0f64, 0f64);
    for &t in &el.triangles {
        for s in samples[t as usize]
            .iter()
            .filter(|s| chosen.contains(&s.camera))
        {
            for (c, &ok) in s.colour.iter().zip(&s.valid) {
                if ok {
                    sum += rgb_to_ycrcb(c.map(f16::to_f32))[0] as f64;
                    cnt += 1.0;
                }
            }
        }
    }
    // NaN marks an element that no chosen view sees: it has no brightness to rank.
    let mean = if cnt > 0.0 {
        (sum / cnt) as f32
    } else {
        f32::NAN
    };
    ResampledViews {
        blends,
        hull,
        mean_y: mean,
        part_tried: tried,
        part_added: added,
    }
}

/// Eq. 5: mean absolute difference between a view's valid texels and their
/// prediction by `blend` (over texels valid in both), averaged over channels.
pub(super) fn prediction_error(
    el: &Element,
    samples: &[Vec<ViewSample>],
    blend: &Blend,
    camera: u32,
) -> f32 {
    let (mut sum, mut cnt) = (0f64, 0usize);
    for &t in &el.triangles {
        let list = &samples[t as usize];
        let Ok(pi) = list.binary_search_by_key(&camera, |s| s.camera) else {
            continue;
        };
        let p = &list[pi];
        let sources: Vec<(&ViewSample, f32)> = blend
            .iter()
            .filter_map(|&(c, w)| {
                list.binary_search_by_key(&c, |s| s.camera)
                    .ok()
                    .map(|k| (&list[k], w))
            })
            .collect();
        for i in 0..p.valid.len() {
            if !p.valid[i] {
                continue;
            }
            let (mut acc, mut ws) = ([0f32; 3], 0f32);
            for (s, w) in &sources {
                if s.valid[i] {
                    for ch in 0..3 {
                        acc[ch] += w * s.colour[i][ch].to_f32();
                    }
                    ws += w;
                }
            }
            if ws > 1e-6 {
                for ch in 0..3 {
                    sum += (acc[ch] / ws - p.colour[i][ch].to_f32()).abs() as f64;
                }
                cnt += 3;
            }
        }
    }
    // Nothing to compare: the view shows texels no current view has.
    if cnt == 0 {
        f32::INFINITY
    } else {
        (sum / cnt as f64) as f32
    }
}
