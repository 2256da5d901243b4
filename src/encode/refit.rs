//! Fitting the surface maps through the renderer. Factoring approximates
//! the resampled light field, which is itself a blurred copy of the photos
//! (texels a pixel and a half apart, views blended on a grid). Given the
//! view maps, a rendered pixel is linear in the surface texels it taps, with
//! exactly the CPU renderer's weights (texel taps, view-map taps, the
//! partition's slots), so the texels that reproduce the training photos
//! best are a linear least-squares problem.
//!
//! The fit goes term by term, so every prefix stays the best it can be: term
//! j's surface maps (every channel that has a term j) are fitted to what the
//! photos show beyond terms 1..j−1, with the later terms left out, by
//! conjugate gradients on the normal equations with a Jacobi preconditioner.
//! Each iteration is one pass over the training views that casts their rays
//! again (nothing per pixel is kept), computes AᵀA p at each fragment and
//! accumulates it per thread. The objective is the squared error in linear
//! RGB over the pixels inside the object's silhouette, plus a ridge term that
//! keeps a texel near its factored value in proportion to how little the
//! photos see of it (a texel no photo pixel taps keeps its value).
//!
//! Measured on the teapot (K = 2, 3 iterations): the training photos'
//! error falls by 16 % (ridge 10) to 28 % (no ridge), but the test views
//! gain at most 0.08 dB, for 5 % more bytes, and lose up to 1.4 dB
//! without the ridge: what the factored maps miss in the photos is mostly
//! not a surface map's to fix. So the fit is off by default (`docs/fidelity.md`).

use super::RefitOptions;
use crate::capture::{Capture, CaptureError, Photo};
use crate::model::{Model, texel_taps, view_taps, ycrcb_to_rgb};
use crate::raycast::Bvh;
use crate::render::{Fragment, GBuffer};
use half::f16;
use rayon::prelude::*;

/// Alpha above which a photo pixel is the object's inside.
pub const INSIDE_ALPHA: f32 = 0.99;

/// The fit's objective after each iteration, per term, for the report and
/// the tests (it never rises).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RefitTrace {
    /// Per term j (0-based): the objective (squared error in linear RGB over
    /// the photos' inside pixels at prefix j + 1, plus the ridge term)
    /// before the fit, then after each iteration, as conjugate gradients
    /// track it.
    pub objective: Vec<Vec<f64>>,
}

/// A training photo as the fit reads it: linear RGB of the object's pixels.
struct Target {
    rgb: Vec<[f16; 3]>,
    object: Vec<bool>,
}

/// Where each (element, channel, term) surface map starts in the flat vector.
struct Layout {
    base: Vec<[Vec<usize>; 3]>,
    len: usize,
}

impl Layout {
    fn new(model: &Model) -> Layout {
        let mut len = 0;
        let base = model
            .maps
            .iter()
            .map(|m| {
                std::array::from_fn(|c| {
                    m.channels[c]
                        .iter()
                        .map(|t| {
                            let b = len;
                            len += t.surface.len();
                            b
                        })
                        .collect()
                })
            })
            .collect();
        Layout { base, len }
    }
}

/// One slot's share of a fragment: where its texels are, their weights, and
/// per channel the view map's value for term `j` and the prefix's sum.
#[derive(Clone, Copy, Default)]
struct Slot {
    /// Flat index of the tapped texels' term-j map start (per channel), plus the slot's offset.
    start: [Option<usize>; 3],
    taps: [(u32, f32); 4],
    /// Term j's view-map value per channel.
    v: [f32; 3],
    /// Terms before j, evaluated (per channel).
    before: [f32; 3],
}

/// The linear map from YCrCb to RGB (the identity for RGB models), as rows.
fn colour_matrix(model: &Model) -> [[f32; 3]; 3] {
    let cols: [[f32; 3]; 3] = match model.geometry.colour {
        crate::model::ColourSpace::YCrCb => {
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]].map(ycrcb_to_rgb)
        }
        crate::model::ColourSpace::Rgb => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };
    // cols[c] is the RGB of a unit in channel c; row r of M holds cols[·][r].
    std::array::from_fn(|r| std::array::from_fn(|c| cols[c][r]))
}

/// The slots of fragment `f` for term `j`, as the renderer sums them.
fn slots(model: &Model, layout: &Layout, f: &Fragment, j: usize) -> Slots {
    let g = &model.geometry;
    let t = f.triangle as usize;
    let taps = texel_taps(g.texels_per_side(t), f.b.0, f.b.1);
    let mut out = Slots::default();
    for k in 0..3 {
        let e = g.triangle_elements[t][k];
        if e == u32::MAX || (0..k).any(|i| g.triangle_elements[t][i] == e) {
            continue;
        }
        let e = e as usize;
        let slot = g.triangle_slots[t][k] as usize;
        let off = g.elements[e].texel_offsets[slot] as usize;
        let vt = view_taps(g.view_res, f.view[k].0, f.view[k].1);
        let mut s = Slot {
            start: [None; 3],
            taps,
            v: [0.0; 3],
            before: [0.0; 3],
        };
        for c in 0..3 {
            let terms = &model.maps[e].channels[c];
            for (i, term) in terms.iter().enumerate().take(j + 1) {
                let v: f32 = vt.iter().map(|&(q, w)| w * term.view[q as usize]).sum();
                if i == j {
                    s.v[c] = v;
                    s.start[c] = Some(layout.base[e][c][j] + off);
                } else {
                    let u: f32 = taps
                        .iter()
                        .map(|&(q, w)| w * term.surface[off + q as usize])
                        .sum();
                    s.before[c] += u * v;
                }
            }
        }
        out.slot[out.n] = s;
        out.n += 1;
    }
    out
}

/// A fragment's slots (at most three), without an allocation per fragment.
#[derive(Default)]
struct Slots {
    slot: [Slot; 3],
    n: usize,
}

impl Slots {
    fn as_slice(&self) -> &[Slot] {
        &self.slot[..self.n]
    }
}

/// Term j's YCrCb at a fragment from the flat vector `x`.
fn apply(slots: &[Slot], x: &[f32]) -> [f32; 3] {
    let mut y = [0f32; 3];
    for s in slots {
        for c in 0..3 {
            if let Some(b) = s.start[c] {
                let u: f32 = s.taps.iter().map(|&(q, w)| w * x[b + q as usize]).sum();
                y[c] += u * s.v[c];
            }
        }
    }
    y
}

/// Adds term j's transpose of a YCrCb gradient `g` at a fragment into `out`.
fn splat(slots: &[Slot], g: [f32; 3], out: &mut [f32]) {
    for s in slots {
        for c in 0..3 {
            if let Some(b) = s.start[c] {
                let a = g[c] * s.v[c];
                for &(q, w) in &s.taps {
                    out[b + q as usize] += w * a;
                }
            }
        }
    }
}

fn mat(m: &[[f32; 3]; 3], v: [f32; 3]) -> [f32; 3] {
    std::array::from_fn(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn mat_t(m: &[[f32; 3]; 3], v: [f32; 3]) -> [f32; 3] {
    std::array::from_fn(|c| m[0][c] * v[0] + m[1][c] * v[1] + m[2][c] * v[2])
}

/// What every pass reads: the model (its maps as fitted so far), the flat
/// layout, the BVH, the training cameras and their photos.
#[derive(Clone, Copy)]
struct Fit<'a> {
    model: &'a Model,
    layout: &'a Layout,
    bvh: &'a Bvh,
    capture: &'a Capture,
    targets: &'a [Target],
}

/// What a pass does at one fragment: its slots, the photo's linear RGB,
/// this thread's accumulator; returns a scalar to sum.
type Visit<'a> = dyn Fn(&[Slot], [f32; 3], &mut [f32]) -> f64 + Sync + 'a;

/// One pass over the training views: per fragment on the object, `each`
/// gets its term-j slots and the photo's linear RGB, and adds into a
/// per-thread vector; the sum of those comes back (with a scalar sum).
fn pass(fit: &Fit<'_>, j: usize, width: usize, each: &Visit<'_>) -> (Vec<f32>, f64) {
    let Fit {
        model,
        layout,
        bvh,
        capture,
        targets,
    } = *fit;
    let geom = &model.geometry;
    capture
        .train
        .par_iter()
        .zip(targets)
        .fold(
            || (vec![0f32; width * layout.len], 0f64),
            |(mut acc, mut sum), (cam, target)| {
                let gb = GBuffer::new(geom, bvh, cam);
                for f in &gb.fragments {
                    let p = f.pixel as usize;
                    if !target.object[p] {
                        continue;
                    }
                    let s = slots(model, layout, f, j);
                    let t = target.rgb[p].map(f16::to_f32);
                    sum += each(s.as_slice(), t, &mut acc);
                }
                (acc, sum)
            },
        )
        .reduce(
            || (vec![0f32; width * layout.len], 0f64),
            |(mut a, s), (b, t)| {
                for (x, y) in a.iter_mut().zip(&b) {
                    *x += y;
                }
                (a, s + t)
            },
        )
}

/// Refits every term's surface maps through the renderer (see the module
/// documentation), `opts.iterations` conjugate-gradient steps per term.
/// `gains`: per training photo, the exposure gain per channel the samples
/// were divided by (empty: none); the photos are fitted divided alike.
pub(super) fn refit(
    model: &mut Model,
    capture: &Capture,
    gains: &[[f32; 3]],
    opts: &RefitOptions,
) -> Result<RefitTrace, CaptureError> {
    let mut trace = RefitTrace::default();
    if opts.iterations == 0 || capture.train.is_empty() {
        return Ok(trace);
    }
    let targets: Vec<Target> = capture
        .train
        .par_iter()
        .enumerate()
        .map(|(i, c)| {
            let img = c.load_image()?;
            let g = gains.get(i).copied().unwrap_or([1.0; 3]);
            Ok(Target {
                rgb: img
                    .pixels
                    .iter()
                    .map(|p| std::array::from_fn(|k| f16::from_f32(p[k] / g[k])))
                    .collect(),
                // The object's inside only: a silhouette pixel blends the
                // object with the background, and fitting a texel to that
                // blend darkens it where other views see it whole.
                object: img
                    .pixels
                    .iter()
                    .map(|p| !img.has_alpha || p[3] > INSIDE_ALPHA)
                    .collect(),
            })
        })
        .collect::<Result<_, CaptureError>>()?;
    let geom = &model.geometry;
    let bvh = Bvh::new(&geom.positions, &geom.triangles);
    let m = colour_matrix(model);
    // (MᵀM)_cc: the RGB squared error a unit of channel c makes.
    let mm: [f32; 3] = std::array::from_fn(|c| (0..3).map(|r| m[r][c] * m[r][c]).sum());
    let layout = Layout::new(model);
    let terms = model
        .maps
        .iter()
        .flat_map(|e| e.channels.iter().map(Vec::len))
        .max()
        .unwrap_or(0);
    let mut x = vec![0f32; layout.len];
    for (e, maps) in model.maps.iter().enumerate() {
        for c in 0..3 {
            for (j, t) in maps.channels[c].iter().enumerate() {
                let b = layout.base[e][c][j];
                x[b..b + t.surface.len()].copy_from_slice(&t.surface);
            }
        }
    }
    for j in 0..terms {
        // r = Aᵀ(b − A x) and the objective ‖A x − b‖²; the diagonal of AᵀA.
        let fit = Fit {
            model,
            layout: &layout,
            bvh: &bvh,
            capture,
            targets: &targets,
        };
        // One pass: r = Aᵀ(b − A x) into the first half, the diagonal of
        // AᵀA into the second, and the objective ‖A x − b‖².
        let len = layout.len;
        let (mut r, obj0) = pass(&fit, j, 2, &|s, t, acc| {
            let y = apply(s, &x);
            let ycc: [f32; 3] =
                std::array::from_fn(|c| y[c] + s.iter().map(|sl| sl.before[c]).sum::<f32>());
            let rgb = mat(&m, ycc);
            let res: [f32; 3] = std::array::from_fn(|c| t[c] - rgb[c]);
            let (grad, diag) = acc.split_at_mut(len);
            splat(s, mat_t(&m, res), grad);
            // (AᵀA)_ii = Σ over fragments of (w_i v_c)² (MᵀM)_cc.
            for sl in s {
                for c in 0..3 {
                    if let Some(b) = sl.start[c] {
                        for &(q, w) in &sl.taps {
                            let a = w * sl.v[c];
                            diag[b + q as usize] += a * a * mm[c];
                        }
                    }
                }
            }
            res.iter().map(|&v| (v as f64) * (v as f64)).sum()
        });
        let diag = r.split_off(len);
        // Ridge toward the factored maps: λ‖x − x₀‖² with λ `opts.ridge`
        // times the median of the diagonal over the texels photos see, so a
        // texel with a typical texel's evidence moves by 1 / (1 + ridge) of
        // what its pixels ask, and one a few grazing pixels see barely.
        let lambda = {
            let mut seen: Vec<f32> = diag.iter().copied().filter(|&d| d > 0.0).collect();
            seen.sort_by(f32::total_cmp);
            seen.get(seen.len() / 2).copied().unwrap_or(0.0) * opts.ridge
        };
        let precond = |v: &[f32]| -> Vec<f32> {
            v.iter()
                .zip(&diag)
                .map(|(&g, &d)| if d > 0.0 { g / (d + lambda) } else { 0.0 })
                .collect()
        };
        let mut z = precond(&r);
        let mut p = z.clone();
        let mut rz: f64 = r.iter().zip(&z).map(|(&a, &b)| a as f64 * b as f64).sum();
        let mut objective = vec![obj0];
        let mut obj = obj0;
        for _ in 0..opts.iterations {
            if rz <= 0.0 {
                break;
            }
            // q = AᵀA p, and pᵀAᵀA p = ‖A p‖² from the same pass.
            let (mut q, mut pap) = pass(&fit, j, 1, &|s, _, acc| {
                let a = mat(&m, apply(s, &p));
                splat(s, mat_t(&m, a), acc);
                a.iter().map(|&v| (v as f64) * (v as f64)).sum()
            });
            for ((qi, &pi), &d) in q.iter_mut().zip(&p).zip(&diag) {
                if d > 0.0 {
                    *qi += lambda * pi;
                    pap += (lambda * pi * pi) as f64;
                }
            }
            if pap <= 0.0 {
                break;
            }
            let alpha = rz / pap;
            for (xi, &pi) in x.iter_mut().zip(&p) {
                *xi += (alpha * pi as f64) as f32;
            }
            for (ri, &qi) in r.iter_mut().zip(&q) {
                *ri -= (alpha * qi as f64) as f32;
            }
            // The objective falls by alpha·rz exactly (in exact arithmetic).
            obj -= alpha * rz;
            objective.push(obj);
            z = precond(&r);
            let rz_new: f64 = r.iter().zip(&z).map(|(&a, &b)| a as f64 * b as f64).sum();
            let beta = rz_new / rz;
            rz = rz_new;
            for (pi, &zi) in p.iter_mut().zip(&z) {
                *pi = zi + (beta * *pi as f64) as f32;
            }
        }
        trace.objective.push(objective);
        // Term j's maps take the fitted values before term j + 1 is fitted.
        for (e, maps) in model.maps.iter_mut().enumerate() {
            for c in 0..3 {
                if let Some(t) = maps.channels[c].get_mut(j) {
                    let b = layout.base[e][c][j];
                    let n = t.surface.len();
                    t.surface.copy_from_slice(&x[b..b + n]);
                }
            }
        }
    }
    Ok(trace)
}
