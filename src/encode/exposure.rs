//! Exposure and white-balance compensation: each training photo's gain per
//! channel, estimated from where the photos overlap on the surface, and
//! divided out of its samples before anything is resampled.
//!
//! A photo taken with auto-exposure is the radiance times a gain g_i per
//! channel (in linear light). Where several photos see a texel, the texel's
//! own level is the median of their gain-corrected samples, and a photo's
//! log gain is the median, over its texels, of how far its samples lie from
//! those levels. Medians, not means: a highlight or a misregistered edge
//! puts one photo far off at a few texels, which moves no median. The two
//! estimates alternate a few times; the gains are then normalised to a
//! geometric mean of 1 (one global reference: the capture's typical
//! exposure).

use super::visibility::ViewSample;
use half::f16;
use rayon::prelude::*;

/// Samples darker than this (linear) carry more quantisation and noise
/// than level, and brighter ones may be clipped: neither votes.
const DARK: f32 = 0.01;
const BRIGHT: f32 = 0.9;
/// Rounds of the alternation: the gains move by well under 0.1 % after
/// the third on the captures measured.
const ROUNDS: usize = 4;
/// Every how many texels of a triangle vote: neighbouring texels repeat
/// each other's evidence (a texel every 1.5 pixels), and a photo's gain is
/// the median of thousands of votes even at a quarter of them.
const TEXEL_STRIDE: usize = 4;

/// A sample level enough to vote: neither dark nor near clipping.
fn usable(v: f32) -> bool {
    v > DARK && v < BRIGHT
}

fn median(v: &mut [f32]) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    Some(*v.select_nth_unstable_by(mid, f32::total_cmp).1)
}

/// Per training photo, its estimated linear gain per channel (1 where a
/// photo shares no texel with another); `samples` are divided by them.
pub(super) fn compensate(samples: &mut [Vec<ViewSample>], cameras: usize) -> Vec<[f32; 3]> {
    let mut votes = Votes::new(samples.len(), cameras);
    for (t, list) in samples.iter().enumerate() {
        for s in list {
            votes.push(t, s);
        }
    }
    let gains = votes.gains(cameras);
    divide(samples, &gains);
    gains
}

/// Voting texels a photo's gain needs, on average: the median of n votes
/// whose log residuals spread by σ lies within about 1.25 σ / √n of its
/// centre, at σ = 0.1 and n = 8,192 some 0.14 % of the gain, below an
/// 8-bit step at mid grey (0.4 %). A capture with more votes than this per
/// photo votes with an even subset of its triangles (every 2nd, 4th, …),
/// so that the survey's memory does not grow with the capture; the
/// teapot's 5,200 per photo all vote, the demo's 21,600 a quarter.
pub(super) const VOTES_PER_PHOTO: usize = 8192;

/// The texels that vote (every [`TEXEL_STRIDE`]-th of a triangle's, of
/// every `stride`-th triangle), all the estimate reads: per triangle, the
/// photos of its sample sets and their voting colours, flat, a texel no
/// photo measured as NaN (which no vote admits). An encode that samples
/// the surface in parts keeps these and nothing more: about 6 bytes per
/// voting texel, at most [`VOTES_PER_PHOTO`] per photo.
pub(super) struct Votes {
    /// Per triangle, its sample sets (every triangle's, voting or not).
    sets: Vec<u32>,
    cameras: Vec<Vec<u32>>,
    colours: Vec<Vec<[f16; 3]>>,
    /// Triangles t with t % stride = 0 vote: the smallest power of two
    /// whose triangles' votes fit `cap` once every set is in. Votes only
    /// grow, so a stride outgrown at any time is outgrown at the end, and
    /// the subset does not depend on the order the sets come in (photo by
    /// photo in a survey, triangle by triangle in a whole encode).
    stride: usize,
    held: usize,
    cap: usize,
}

/// Triangles whose residuals are gathered at a time: their lists are
/// what the estimate holds beyond the votes and one channel's residuals.
const PIECE: usize = 4096;

/// The voting texels of a triangle with `texels` texels.
pub(super) fn voting_texels(texels: usize) -> usize {
    texels.div_ceil(TEXEL_STRIDE)
}

impl Votes {
    pub(super) fn new(triangles: usize, photos: usize) -> Votes {
        Votes::with_cap(triangles, VOTES_PER_PHOTO * photos.max(1))
    }

    fn with_cap(triangles: usize, cap: usize) -> Votes {
        Votes {
            sets: vec![0; triangles],
            cameras: vec![Vec::new(); triangles],
            colours: vec![Vec::new(); triangles],
            stride: 1,
            held: 0,
            cap,
        }
    }

    /// Adds one sample set of triangle t (sets in photo order).
    pub(super) fn push(&mut self, t: usize, s: &ViewSample) {
        self.sets[t] += 1;
        if t % self.stride != 0 {
            return;
        }
        self.cameras[t].push(s.camera);
        let c = &mut self.colours[t];
        let before = c.len();
        for (i, colour) in s.colour.iter().enumerate().step_by(TEXEL_STRIDE) {
            c.push(if s.valid[i] { *colour } else { [f16::NAN; 3] });
        }
        self.held += c.len() - before;
        // Triangle 0 always votes: the stride stops where it alone is left.
        while self.held > self.cap && self.stride < self.sets.len() {
            self.stride *= 2;
            for u in (self.stride / 2..self.sets.len()).step_by(self.stride) {
                self.held -= self.colours[u].len();
                self.cameras[u] = Vec::new();
                self.colours[u] = Vec::new();
            }
        }
    }

    /// Sample sets per triangle.
    pub(super) fn sets(&self) -> impl Iterator<Item = usize> + '_ {
        self.sets.iter().map(|&n| n as usize)
    }

    /// Per training photo, the linear gain per channel.
    pub(super) fn gains(&self, cameras: usize) -> Vec<[f32; 3]> {
        let mut gains = vec![[1f32; 3]; cameras];
        for ch in 0..3 {
            let log_gain = self.estimate(cameras, ch);
            for (g, a) in gains.iter_mut().zip(&log_gain) {
                g[ch] = a.exp();
            }
        }
        gains
    }

    /// Per voting texel of triangle t that has two usable samples or more,
    /// each usable sample's camera and (log sample − the texel's level).
    fn residuals(&self, t: usize, ch: usize, a: &[f32], out: &mut Vec<(u32, f32)>) {
        let (cams, colours) = (&self.cameras[t], &self.colours[t]);
        if cams.len() < 2 {
            return;
        }
        let n = colours.len() / cams.len();
        let mut level = Vec::with_capacity(cams.len());
        for i in 0..n {
            let at = |k: usize| colours[k * n + i][ch].to_f32();
            level.clear();
            level.extend(
                (0..cams.len())
                    .filter(|&k| usable(at(k)))
                    .map(|k| at(k).ln() - a[cams[k] as usize]),
            );
            if level.len() < 2 {
                continue;
            }
            let Some(m) = median(&mut level) else {
                continue;
            };
            for (k, &c) in cams.iter().enumerate() {
                if usable(at(k)) {
                    out.push((c, at(k).ln() - m));
                }
            }
        }
    }

    /// Every residual of channel `ch` under the log gains `a`, handed to
    /// `take` in triangle order, a piece of triangles computed at a time.
    fn each_residual(&self, ch: usize, a: &[f32], mut take: impl FnMut(u32, f32)) {
        let triangles = self.cameras.len();
        for start in (0..triangles).step_by(PIECE) {
            let lists: Vec<Vec<(u32, f32)>> = (start..(start + PIECE).min(triangles))
                .into_par_iter()
                .map(|t| {
                    let mut out = Vec::new();
                    self.residuals(t, ch, a, &mut out);
                    out
                })
                .collect();
            for (c, r) in lists.into_iter().flatten() {
                take(c, r);
            }
        }
    }

    /// One channel's log gains.
    fn estimate(&self, cameras: usize, ch: usize) -> Vec<f32> {
        let mut a = vec![0f32; cameras];
        // Which samples vote does not depend on the gains: count them per
        // camera once and give each camera's residuals exactly that room.
        let mut counts = vec![0usize; cameras];
        for (cams, colours) in self.cameras.iter().zip(&self.colours) {
            if cams.len() < 2 {
                continue;
            }
            let n = colours.len() / cams.len();
            for i in 0..n {
                let voting =
                    || (0..cams.len()).filter(|&k| usable(colours[k * n + i][ch].to_f32()));
                if voting().nth(1).is_some() {
                    voting().for_each(|k| counts[cams[k] as usize] += 1);
                }
            }
        }
        let mut per_camera: Vec<Vec<f32>> = counts.iter().map(|&n| Vec::with_capacity(n)).collect();
        for _ in 0..ROUNDS {
            per_camera.iter_mut().for_each(Vec::clear);
            // Per camera, every (log sample − texel level) it contributes.
            self.each_residual(ch, &a, |c, r| per_camera[c as usize].push(r));
            let mut next: Vec<f32> = per_camera
                .iter_mut()
                .map(|r| median(r).unwrap_or(0.0))
                .collect();
            let seen: Vec<usize> = (0..cameras)
                .filter(|&c| !per_camera[c].is_empty())
                .collect();
            if !seen.is_empty() {
                let mean = seen.iter().map(|&c| next[c] as f64).sum::<f64>() / seen.len() as f64;
                for &c in &seen {
                    next[c] -= mean as f32;
                }
            }
            a = next;
        }
        a
    }
}

/// Divides each sample by its photo's gains.
pub(super) fn divide(samples: &mut [Vec<ViewSample>], gains: &[[f32; 3]]) {
    samples.par_iter_mut().for_each(|list| {
        for s in list.iter_mut() {
            let g = gains[s.camera as usize];
            for c in s.colour.iter_mut() {
                for ch in 0..3 {
                    c[ch] = f16::from_f32(c[ch].to_f32() / g[ch]);
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(camera: u32, colours: &[f32]) -> ViewSample {
        ViewSample {
            camera,
            k: 1.0,
            colour: colours.iter().map(|&v| [f16::from_f32(v); 3]).collect(),
            valid: vec![true; colours.len()],
            filled: Vec::new(),
        }
    }

    /// Photos 0..4 of triangles 0..40 (10 texels each, so 3 voting), each
    /// photo at its gain: a level per texel that varies over the surface.
    fn drawn(gains: &[f32]) -> Vec<Vec<ViewSample>> {
        (0..40usize)
            .map(|t| {
                (0..gains.len() as u32)
                    .map(|c| {
                        let levels: Vec<f32> = (0..10)
                            .map(|i| {
                                let level = 0.05 + 0.6 * (((t * 10 + i) * 37 % 101) as f32 / 101.0);
                                level * gains[c as usize]
                            })
                            .collect();
                        sample(c, &levels)
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn a_capped_vote_keeps_the_smallest_even_subset_whatever_order_the_sets_come_in() {
        let gains = [0.8f32, 1.0, 1.25, 1.1];
        let samples = drawn(&gains);
        // 40 triangles × 4 photos × 3 votes = 480; a cap of 100 leaves every
        // 8th triangle (5 × 12 = 60 votes; every 4th would hold 120).
        let by_triangle = {
            let mut v = Votes::with_cap(40, 100);
            for (t, list) in samples.iter().enumerate() {
                list.iter().for_each(|s| v.push(t, s));
            }
            v
        };
        let by_photo = {
            let mut v = Votes::with_cap(40, 100);
            for c in 0..4 {
                for (t, list) in samples.iter().enumerate() {
                    v.push(t, &list[c]);
                }
            }
            v
        };
        for v in [&by_triangle, &by_photo] {
            assert_eq!(v.stride, 8);
            assert_eq!(v.held, 60);
            assert!(v.sets().all(|n| n == 4), "every set still counted");
            for t in 0..40 {
                assert_eq!(v.colours[t].len(), if t % 8 == 0 { 12 } else { 0 });
            }
        }
        assert_eq!(by_triangle.colours, by_photo.colours);
        assert_eq!(
            by_triangle.cameras.iter().map(Vec::len).collect::<Vec<_>>(),
            by_photo.cameras.iter().map(Vec::len).collect::<Vec<_>>()
        );
        // The subset still finds the gains, as every triangle does.
        let whole = {
            let mut v = Votes::with_cap(40, usize::MAX);
            for (t, list) in samples.iter().enumerate() {
                list.iter().for_each(|s| v.push(t, s));
            }
            v.gains(4)
        };
        let mean_log = gains.iter().map(|g| g.ln()).sum::<f32>() / 4.0;
        for found in [by_triangle.gains(4), by_photo.gains(4), whole] {
            for (g, want) in found.iter().zip(gains) {
                let want = (want.ln() - mean_log).exp();
                assert!((g[1] / want - 1.0).abs() < 0.01, "{g:?} vs {want}");
            }
        }
        // A cap below one triangle's votes leaves triangle 0 alone, not none.
        let mut v = Votes::with_cap(40, 1);
        for (t, list) in samples.iter().enumerate() {
            list.iter().for_each(|s| v.push(t, s));
        }
        assert_eq!((v.stride, v.held), (64, 12));
    }

    #[test]
    fn gains_drawn_into_overlapping_photos_are_found_and_divided_out() {
        // Four photos of 30 triangles × 10 texels of varied levels, each
        // photo with its own gain, one of them with a highlight at a few
        // texels that the medians must ignore.
        let gains = [0.8f32, 1.0, 1.25, 1.1];
        let mean_log = gains.iter().map(|g| g.ln()).sum::<f32>() / 4.0;
        let mut samples: Vec<Vec<ViewSample>> = (0..30)
            .map(|t| {
                (0..4u32)
                    .map(|c| {
                        let levels: Vec<f32> = (0..10)
                            .map(|i| {
                                let base = 0.05 + 0.6 * (((t * 10 + i) * 37 % 101) as f32 / 101.0);
                                let spec = if c == 2 && i < 3 { 3.0 } else { 1.0 };
                                (base * gains[c as usize] * spec).min(0.99)
                            })
                            .collect();
                        sample(c, &levels)
                    })
                    .collect()
            })
            .collect();
        let before: f32 = samples[5][0].colour[4][1].to_f32();
        let found = compensate(&mut samples, 4);
        for (g, want) in found.iter().zip(gains) {
            let want = (want.ln() - mean_log).exp();
            for ch in 0..3 {
                assert!((g[ch] / want - 1.0).abs() < 0.01, "{g:?} vs {want}");
            }
        }
        // Divided out: every photo now agrees at a texel without the highlight.
        let after: Vec<f32> = (0..4)
            .map(|c| samples[5][c].colour[4][1].to_f32())
            .collect();
        for v in &after {
            assert!((v / after[1] - 1.0).abs() < 0.01, "{after:?}");
        }
        assert!((after[0] - before / found[0][1]).abs() < 1e-3);
    }
}
