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
    let votes: Vec<Vec<ViewSample>> = samples.par_iter().map(|l| thin(l)).collect();
    let gains = estimate_gains(&votes, cameras);
    divide(samples, &gains);
    gains
}

/// The texels of a triangle's samples that vote (every [`TEXEL_STRIDE`]-th):
/// all the estimate reads, so an encode that samples the surface in parts
/// keeps these of every triangle and nothing more.
pub(super) fn thin(list: &[ViewSample]) -> Vec<ViewSample> {
    list.iter().map(thin_one).collect()
}

/// One sample's voting texels.
pub(super) fn thin_one(s: &ViewSample) -> ViewSample {
    ViewSample {
        camera: s.camera,
        k: s.k,
        colour: s.colour.iter().step_by(TEXEL_STRIDE).copied().collect(),
        valid: s.valid.iter().step_by(TEXEL_STRIDE).copied().collect(),
        filled: Vec::new(),
    }
}

/// Per training photo, the linear gain per channel, from every triangle's
/// voting texels ([`thin`]).
pub(super) fn estimate_gains(votes: &[Vec<ViewSample>], cameras: usize) -> Vec<[f32; 3]> {
    let mut gains = vec![[1f32; 3]; cameras];
    for ch in 0..3 {
        let log_gain = estimate(votes, cameras, ch);
        for (g, a) in gains.iter_mut().zip(&log_gain) {
            g[ch] = a.exp();
        }
    }
    gains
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

/// One channel's log gains, from the voting texels.
fn estimate(samples: &[Vec<ViewSample>], cameras: usize, ch: usize) -> Vec<f32> {
    let mut a = vec![0f32; cameras];
    for _ in 0..ROUNDS {
        // Per camera, every (log sample − texel level) it contributes.
        let residuals: Vec<Vec<(u32, f32)>> = samples
            .par_iter()
            .map(|list| {
                let mut out = Vec::new();
                if list.len() < 2 {
                    return out;
                }
                let n = list[0].valid.len();
                let mut level = Vec::with_capacity(list.len());
                for i in 0..n {
                    level.clear();
                    level.extend(list.iter().filter_map(|s| {
                        let v = s.colour[i][ch].to_f32();
                        (s.valid[i] && v > DARK && v < BRIGHT)
                            .then(|| v.ln() - a[s.camera as usize])
                    }));
                    if level.len() < 2 {
                        continue;
                    }
                    let Some(m) = median(&mut level) else {
                        continue;
                    };
                    for s in list {
                        let v = s.colour[i][ch].to_f32();
                        if s.valid[i] && v > DARK && v < BRIGHT {
                            out.push((s.camera, v.ln() - m));
                        }
                    }
                }
                out
            })
            .collect();
        let mut per_camera: Vec<Vec<f32>> = vec![Vec::new(); cameras];
        for list in residuals {
            for (c, r) in list {
                per_camera[c as usize].push(r);
            }
        }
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
