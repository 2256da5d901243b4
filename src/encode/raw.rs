//! The unfactored resampled light field, rendered as the bound that
//! factoring approaches.

use super::views::Blend;
use super::visibility::ViewSample;
use crate::model::{LightField, view_taps};
use std::sync::Arc;

/// The unfactored field: each element's cell blends over its views, read
/// straight from the texel samples.
pub struct RawField {
    pub(super) samples: Arc<Vec<Vec<ViewSample>>>,
    /// Per triangle and texel: mean linear RGB over its valid samples.
    pub(super) fallback: Arc<Vec<Vec<[f32; 3]>>>,
    /// Per element, per view cell: the blend.
    pub(super) blends: Vec<Vec<Blend>>,
    /// Per element, per disc cell: whether its views' hull covers it.
    pub(super) hull: Vec<Vec<bool>>,
    /// Per size class: slot weights per texel.
    pub(super) weight_tables: Vec<Vec<[f32; 3]>>,
    pub(super) triangle_class: Vec<u8>,
    pub(super) triangle_elements: Vec<[u32; 3]>,
    pub(super) view_res: u32,
}

impl RawField {
    /// Partition weight of element `e` at texel `i` of triangle `t` (summing
    /// slots that share the element, as a degenerate triangle's do).
    pub(super) fn weight(&self, e: usize, t: usize, i: usize) -> f32 {
        let tab = &self.weight_tables[self.triangle_class[t] as usize][i];
        (0..3)
            .filter(|&k| self.triangle_elements[t][k] as usize == e)
            .map(|k| tab[k])
            .sum()
    }

    /// Resampled linear RGB of texel `i` of triangle `t` at view cell `c` of
    /// element `e`, before partition weighting, and whether any view was valid.
    pub(super) fn value(&self, e: usize, t: usize, i: usize, c: usize) -> ([f32; 3], bool) {
        let mut acc = [0f32; 3];
        let mut wsum = 0f32;
        for &(cam, w) in &self.blends[e][c] {
            if let Ok(k) = self.samples[t].binary_search_by_key(&cam, |s| s.camera) {
                let s = &self.samples[t][k];
                if s.usable(i) {
                    for ch in 0..3 {
                        acc[ch] += w * s.colour[i][ch].to_f32();
                    }
                    wsum += w;
                }
            }
        }
        if wsum > 1e-6 {
            (acc.map(|v| v / wsum), true)
        } else {
            (self.fallback[t][i], false)
        }
    }
}

impl LightField for RawField {
    fn eval(
        &self,
        e: usize,
        _slot: usize,
        t: usize,
        taps: &[(u32, f32); 4],
        view: (f32, f32),
    ) -> [f32; 3] {
        let mut out = [0f32; 3];
        for (c, wc) in view_taps(self.view_res, view.0, view.1) {
            if wc == 0.0 {
                continue;
            }
            for &(i, wt) in taps {
                if wt == 0.0 {
                    continue;
                }
                let w = wc * wt * self.weight(e, t, i as usize);
                let (v, _) = self.value(e, t, i as usize, c as usize);
                for ch in 0..3 {
                    out[ch] += w * v[ch];
                }
            }
        }
        out
    }
}
