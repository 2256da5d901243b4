//! The writer's 8-bit quantisation: each map's bias and scale, and the
//! coarsest step a map may take for the rounding of all the maps that meet
//! at a pixel to stay within a budget in the displayed image
//! (`WriteInfo::quantum`).
//!
//! A map's step is its range / 255 unless that is finer than its floor.
//! The floor turns the budget, in displayed (sRGB) units, into the map's
//! own units: a surface value's error reaches a pixel multiplied by the
//! view map it meets (its RMS), a view value's by the surface values
//! (theirs), and a linear error moves the display by the sRGB curve's slope
//! at the triangle's level (its terms 1 at the mean view, as R, G, B). The
//! roundings of the maps that meet at a pixel are independent, so the budget
//! is split between them by variance. Flat maps (most chroma patches, dim
//! surfaces) then take a few levels instead of spreading their noise over
//! 256, which is what zstd spent the bytes on.

use crate::model::{ColourSpace, Geometry, disc_cells, texel_count, ycrcb_to_rgb};
use crate::model::{TermMaps, TermRef};
use rayon::prelude::*;
use std::collections::HashMap;

/// 8-bit affine quantisation: (bytes, scale, bias) with bias = min and scale
/// = the range, or 255 steps of `step` where the range is finer than that.
pub(super) fn quantise(
    values: impl Iterator<Item = f32> + Clone,
    step: f32,
) -> (Vec<u8>, f32, f32) {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for v in values.clone() {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return (values.map(|_| 0).collect(), 0.0, 0.0);
    }
    let scale = if hi > lo {
        (hi - lo).max(255.0 * step)
    } else {
        0.0
    };
    let q = values
        .map(|v| {
            if scale > 0.0 {
                ((v - lo) / scale * 255.0).round().clamp(0.0, 255.0) as u8
            } else {
                0
            }
        })
        .collect();
    (q, scale, lo)
}

/// Slope of the sRGB encoding at linear value `l`: how far the displayed
/// value moves per unit of linear error there.
fn srgb_slope(l: f32) -> f32 {
    if l <= 0.003_130_8 {
        12.92
    } else {
        1.055 / 2.4 * l.powf(1.0 / 2.4 - 1.0)
    }
}

/// d(R, G, B) / d(channel c) of the colour space.
fn channel_rgb(colour: ColourSpace, c: usize) -> [f32; 3] {
    let mut u = [0.0; 3];
    u[c] = 1.0;
    match colour {
        // ycrcb_to_rgb is linear: its response to a unit in channel c.
        ColourSpace::YCrCb => ycrcb_to_rgb(u),
        ColourSpace::Rgb => u,
    }
}

/// A map's bits, hashed (fixed keys: the same on every run).
fn map_hash(v: &[f32]) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for x in v {
        x.to_bits().hash(&mut h);
    }
    h.finish()
}

fn rms(v: impl Iterator<Item = f32>) -> f32 {
    let (mut s, mut n) = (0f64, 0usize);
    for x in v {
        s += x as f64 * x as f64;
        n += 1;
    }
    if n == 0 {
        0.0
    } else {
        (s / n as f64).sqrt() as f32
    }
}

/// Step floors, in each map's own units; all zero when the quantum is 0
/// (the range / 255 rule alone). What they need of every term but the
/// first is one term at a time ([`Floors::term`]).
pub(super) struct Floors {
    /// Per triangle and channel: displayed error per unit of linear error
    /// in that channel (RMS over R, G, B).
    gain: Vec<[f32; 3]>,
    quantum: f32,
    /// Per channel: 1 / √(maps whose rounding meets at a pixel).
    share: [f32; 3],
}

/// One term's view statistics, per element and channel (`None` where the
/// element holds no such term): its view map's RMS over the disc cells,
/// and whether another element holds the same map bit for bit (a shared
/// codeword: floored alike such maps would no longer repeat, which is
/// what makes them cheap).
pub(super) struct TermFloors(Vec<[Option<ViewStats>; 3]>);

#[derive(Clone, Copy)]
pub(super) struct ViewStats {
    rms: f32,
    shared: bool,
}

impl Floors {
    /// `quantum`: the step in displayed sRGB units (1/255 = one 8-bit
    /// level); `counts`: the terms each element holds per channel;
    /// `first`: term 1 of every element.
    pub(super) fn new(
        g: &Geometry,
        counts: &[[usize; 3]],
        first: &TermMaps<'_>,
        quantum: f32,
    ) -> Floors {
        let disc = disc_cells(g.view_res);
        let quantum = if quantum.is_finite() && quantum > 0.0 {
            quantum
        } else {
            0.0
        };
        if quantum == 0.0 {
            return Floors {
                gain: Vec::new(),
                quantum,
                share: [0.0; 3],
            };
        }
        // Term 1 at the mean view, per element and channel.
        // Each element's and triangle's figures are independent: in parallel.
        let mean_view: Vec<[f32; 3]> = first
            .par_iter()
            .map(|m| {
                std::array::from_fn(|c| {
                    m[c].map_or(0.0, |t| {
                        let s: f64 = disc
                            .iter()
                            .map(|&i| t.view.get(i as usize).copied().unwrap_or(0.0) as f64)
                            .sum();
                        (s / disc.len().max(1) as f64) as f32
                    })
                })
            })
            .collect();
        let gain = (0..g.triangles.len())
            .into_par_iter()
            .map(|t| {
                let tex = texel_count(g.texels_per_side(t)) as usize;
                // The triangle's level: its elements' parts add up to it.
                let mut level = [0f32; 3];
                for slot in 0..3 {
                    let e = g.triangle_elements[t][slot];
                    let Some(el) = g.elements.get(e as usize) else {
                        continue;
                    };
                    let off = el.texel_offsets[g.triangle_slots[t][slot] as usize] as usize;
                    for (c, l) in level.iter_mut().enumerate() {
                        if let Some(t1) = first[e as usize][c]
                            && let Some(vals) = t1.surface.get(off..off + tex)
                        {
                            let m = vals.iter().map(|&x| x as f64).sum::<f64>() / tex.max(1) as f64;
                            *l += m as f32 * mean_view[e as usize][c];
                        }
                    }
                }
                let rgb = match g.colour {
                    ColourSpace::YCrCb => ycrcb_to_rgb(level),
                    ColourSpace::Rgb => level,
                };
                let slope = rgb.map(|l| srgb_slope(l.max(0.0)));
                std::array::from_fn(|c| {
                    let d = channel_rgb(g.colour, c);
                    ((0..3).map(|j| (d[j] * slope[j]).powi(2)).sum::<f32>() / 3.0).sqrt()
                })
            })
            .collect();
        // A pixel meets three elements (a triangle's slots), each with a
        // surface and a view map per term: independent roundings whose
        // variances add, so each gets 1/n of the budget's.
        let share = std::array::from_fn(|c| {
            let n = counts.iter().map(|m| m[c]).max().unwrap_or(0);
            1.0 / ((6 * n.max(1)) as f32).sqrt()
        });
        Floors {
            gain,
            quantum,
            share,
        }
    }

    /// The view statistics of one term (`maps`: that term of every element).
    pub(super) fn term(&self, g: &Geometry, maps: &TermMaps<'_>) -> TermFloors {
        if self.quantum == 0.0 {
            return TermFloors(Vec::new());
        }
        let disc = disc_cells(g.view_res);
        // Each view map hashed once (a collision only leaves a map
        // unfloored), then counted per channel.
        let hashes: Vec<[Option<u64>; 3]> = maps
            .par_iter()
            .map(|m| m.map(|t| t.map(|t| map_hash(t.view))))
            .collect();
        let mut count: HashMap<(usize, u64), u32> = HashMap::new();
        for h in &hashes {
            for (c, x) in h.iter().enumerate() {
                if let Some(x) = x {
                    *count.entry((c, *x)).or_default() += 1;
                }
            }
        }
        TermFloors(
            maps.par_iter()
                .zip(&hashes)
                .map(|(m, h)| {
                    std::array::from_fn(|c| {
                        let (t, x) = (m[c]?, h[c]?);
                        Some(ViewStats {
                            rms: rms(disc
                                .iter()
                                .map(|&i| t.view.get(i as usize).copied().unwrap_or(0.0))),
                            shared: count[&(c, x)] > 1,
                        })
                    })
                })
                .collect(),
        )
    }

    fn step(&self, gain: f32, c: usize) -> f32 {
        let s = self.quantum * self.share[c] / gain;
        if gain > 0.0 && s.is_finite() { s } else { 0.0 }
    }

    /// Floor of triangle `t`'s patch in channel `c` of element `e`, in
    /// the term `tf` describes.
    pub(super) fn surface(&self, tf: &TermFloors, t: usize, e: usize, c: usize) -> f32 {
        match tf.0.get(e).and_then(|v| v[c]) {
            Some(v) => self.step(self.gain[t][c] * v.rms, c),
            None => 0.0,
        }
    }

    /// Floor of element `e`'s view map in channel `c`, `term` being its
    /// maps in the term `tf` describes.
    pub(super) fn view(
        &self,
        tf: &TermFloors,
        g: &Geometry,
        term: TermRef<'_>,
        e: usize,
        c: usize,
    ) -> f32 {
        match tf.0.get(e).and_then(|v| v[c]) {
            Some(v) if !v.shared => {}
            _ => return 0.0,
        }
        let el = &g.elements[e];
        // RMS over the element's texels of surface value × display gain.
        let (mut s, mut n) = (0f64, 0usize);
        for (i, &t) in el.triangles.iter().enumerate() {
            let start = el.texel_offsets[i] as usize;
            let end = el
                .texel_offsets
                .get(i + 1)
                .map_or(el.rows as usize, |&o| o as usize);
            let gain = self.gain[t as usize][c] as f64;
            for &x in term.surface.get(start..end).unwrap_or(&[]) {
                s += (x as f64 * gain).powi(2);
                n += 1;
            }
        }
        let gain = if n == 0 {
            0.0
        } else {
            (s / n as f64).sqrt() as f32
        };
        self.step(gain, c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ElementMaps, Geometry, Model, Partition, Term};
    use crate::model::{MapSource, ModelSource};

    /// Element 0's floors in luma, term 1 (triangle 0's patch, then the
    /// view map), as the writer finds them.
    fn floors_of(model: &Model, quantum: f32) -> (f32, f32) {
        let src = ModelSource::new(model);
        let counts = src.counts().to_vec();
        let g = model.geometry.clone();
        let mut out = (f32::NAN, f32::NAN);
        src.with_term(0, &mut |maps| {
            let f = Floors::new(&g, &counts, maps, quantum);
            let tf = f.term(&g, maps);
            let t = maps[0][0].expect("element 0 holds a luma term");
            out = (f.surface(&tf, 0, 0, 0), f.view(&tf, &g, t, 0, 0));
            Ok(())
        })
        .expect("a model in memory reads");
        out
    }
    use glam::Vec3;

    #[test]
    fn a_floor_coarsens_the_step_and_bounds_the_error_by_half_of_it() {
        let vals = [0.10f32, 0.1004, 0.1011, 0.1019, 0.1020];
        // No floor: the range over 255 steps, the error within range / 510.
        let (q, scale, bias) = quantise(vals.iter().copied(), 0.0);
        assert_eq!((scale, bias, q[0], q[4]), (0.1020 - 0.10, 0.10, 0, 255));
        // A floor of 0.0005: 255 of its steps, each value within 0.00025.
        let (q, scale, bias) = quantise(vals.iter().copied(), 0.0005);
        assert!((scale - 0.1275).abs() < 1e-6, "{scale}");
        assert_eq!(q, vec![0, 1, 2, 4, 4]);
        for (&v, &b) in vals.iter().zip(&q) {
            let back = bias + scale * b as f32 / 255.0;
            assert!((back - v).abs() <= 0.000_25 + 1e-7, "{v} -> {back}");
        }
        // A floor finer than the range changes nothing.
        assert_eq!(
            quantise(vals.iter().copied(), 1e-7),
            quantise(vals.iter().copied(), 0.0)
        );
        // A constant map stays exact.
        assert_eq!(
            quantise([0.3f32; 4].into_iter(), 0.01),
            (vec![0; 4], 0.0, 0.3)
        );
    }

    /// One triangle of class 2 (3 texels) whose slot 0 is element 0, luma
    /// only, a 4×4 view grid (12 disc cells).
    fn one_triangle(surface: [f32; 3], view: f32) -> Model {
        let el = crate::model::Element {
            triangles: vec![0],
            texel_offsets: vec![0],
            rows: 3,
            frame: [Vec3::X, Vec3::Y, Vec3::Z],
            centre: Vec3::ZERO,
        };
        let mut maps = ElementMaps::default();
        maps.channels[0].push(Term {
            surface: surface.to_vec(),
            view: vec![view; 16],
        });
        Model {
            geometry: Geometry {
                positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
                normals: vec![Vec3::Z; 3],
                triangles: vec![[0, 1, 2]],
                partition: Partition::Edge,
                elements: vec![el],
                triangle_elements: vec![[0, u32::MAX, u32::MAX]],
                triangle_slots: vec![[0, 0, 0]],
                size_classes: vec![2],
                triangle_class: vec![0],
                view_res: 4,
                colour: Default::default(),
            },
            maps: vec![maps],
            coarse: Vec::new(),
        }
    }

    #[test]
    fn floors_follow_the_display_slope_and_the_other_map() {
        let quantum = 2.0 / 255.0;
        let model = one_triangle([0.4, 0.5, 0.6], 0.25);
        // Level: mean surface 0.5 × mean view 0.25 = 0.125 in Y, so R = G = B
        // = 0.125, where sRGB's slope is 1.055 / 2.4 · 0.125^(1/2.4 − 1).
        let slope = 1.055 / 2.4 * 0.125f64.powf(1.0 / 2.4 - 1.0);
        // One term: six roundings meet at a pixel (3 slots × surface, view).
        let share = quantum as f64 / 6f64.sqrt();
        let want_surface = share / (slope * 0.25);
        let rms_surface = ((0.16 + 0.25 + 0.36) / 3.0f64).sqrt();
        let want_view = share / (slope * rms_surface);
        let got = floors_of(&model, quantum);
        let got = (got.0 as f64, got.1 as f64);
        assert!(
            (got.0 / want_surface - 1.0).abs() < 1e-4,
            "{got:?} vs {want_surface}"
        );
        assert!(
            (got.1 / want_view - 1.0).abs() < 1e-4,
            "{got:?} vs {want_view}"
        );
        // A surface ten times dimmer is floored finer, by the sRGB curve's
        // steeper slope there (10^0.583 = 3.8 times).
        let dim = one_triangle([0.04, 0.05, 0.06], 0.25);
        let ratio = got.0 / floors_of(&dim, quantum).0 as f64;
        assert!(
            (ratio / 10f64.powf(1.0 - 1.0 / 2.4) - 1.0).abs() < 1e-3,
            "{ratio}"
        );
        // No quantum: no floor.
        assert_eq!(floors_of(&model, 0.0), (0.0, 0.0));
    }

    #[test]
    fn shared_view_maps_keep_their_bits_alike() {
        // Two elements holding the same view map bit for bit get no floor
        // on it (floored by their own surfaces they would stop repeating).
        let mut model = one_triangle([0.4, 0.5, 0.6], 0.25);
        model.maps.push(model.maps[0].clone());
        model.geometry.elements.push(crate::model::Element {
            triangles: Vec::new(),
            texel_offsets: Vec::new(),
            rows: 0,
            ..model.geometry.elements[0].clone()
        });
        let (surface, view) = floors_of(&model, 2.0 / 255.0);
        assert_eq!(view, 0.0);
        assert!(surface > 0.0);
    }
}
