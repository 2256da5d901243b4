//! What a capture will make the encoder fight, from its sampling stage:
//! how far the photos' exposures spread, how well the mesh's outline fits
//! each photo's mask (a pose error shows as an outline off its mask), and
//! how much of the surface the photos disagree on after both are repaired
//! (misregistration, highlights, occluders the mesh lacks); before those,
//! whether the mesh lies off the masks enough for the encoder to fit it
//! (`mesh_fit`). `lfm capture info` prints it.

use super::{Options, Result, Sampled, sample};
use crate::capture::Capture;
use crate::model::texel_count;
use serde::Serialize;

/// Two neighbouring photos' samples of a texel disagree when they differ by
/// more than this share of the brighter: well registered, they agree to the
/// 8-bit noise and the little a highlight moves between neighbouring views
/// (a few per cent); a ghost, a seam or an occluder the mesh lacks moves
/// them by more.
pub const DISAGREE: f32 = 0.1;

/// One photo named with a figure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Named {
    /// The photo.
    pub photo: String,
    /// Its figure.
    pub value: f64,
}

/// Below this (linear) a difference is the 8-bit encode's noise in a dark
/// region (two sRGB levels near 0.1), not disagreement.
pub const NOISE: f32 = 0.02;

/// What fitting the mesh to the masks did (see `encode::mesh_fit`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeshFitted {
    /// The outline's RMS distance to the masks before the fit, pixels.
    pub before_px: f64,
    /// After it.
    pub after_px: f64,
    /// Triangles before.
    pub triangles_before: usize,
    /// Triangles after (each subdivision splits every one into four).
    pub triangles_after: usize,
}

/// The capture's flaws as the encoder sees them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnosis {
    /// The fit of an approximate mesh to the masks, where the encoder makes
    /// one; the figures below are then of the fitted mesh.
    pub mesh_fit: Option<MeshFitted>,
    /// RMS over the photos of the log luma gain exposure compensation finds.
    pub exposure_log_spread: f64,
    /// The photos whose gain lies farthest from 1 (gain).
    pub exposure_farthest: Vec<Named>,
    /// RMS distance of the mesh's outline to the masks' contours with the
    /// poses as given, in pixels (about 0.2 px when the poses are right).
    pub outline_px: f64,
    /// The photos whose outline lies farthest off their mask (pixels).
    pub outline_worst: Vec<Named>,
    /// RMS correction the pose refinement makes, in pixels.
    pub pose_correction_px: f64,
    /// Share of the sampled surface (by area, over each photo's samples
    /// against its nearest photo's) where neighbouring photos disagree by
    /// more than [`DISAGREE`] after both remedies.
    pub disagreeing_share: f64,
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

fn worst(capture: &Capture, v: &[f64], key: impl Fn(f64) -> f64) -> Vec<Named> {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| key(v[b]).total_cmp(&key(v[a])));
    order
        .into_iter()
        .take(3)
        .filter_map(|i| {
            capture.train.get(i).map(|c| Named {
                photo: c.name.clone(),
                value: v[i],
            })
        })
        .collect()
}

/// Runs the sampling stage with the default remedies and summarises it.
pub fn diagnose(capture: &Capture) -> Result<Diagnosis> {
    let opts = Options::default();
    let (capture, fit) = super::with_fitted_mesh(capture.clone(), &opts)?;
    let s = sample(&capture, &opts)?;
    let mut d = summarise(&capture, &s);
    d.mesh_fit = fit.map(|f| MeshFitted {
        before_px: f.before_px,
        after_px: f.after_px,
        triangles_before: f.triangles_before,
        triangles_after: f.mesh.triangles.len(),
    });
    Ok(d)
}

fn summarise(capture: &Capture, s: &Sampled) -> Diagnosis {
    let luma: Vec<f64> = s
        .exposure_gains
        .iter()
        .map(|g| (0.299 * g[0] + 0.587 * g[1] + 0.114 * g[2]) as f64)
        .collect();
    let before: Vec<f64> = s.pose_fits.iter().map(|p| p.outline_before_px).collect();
    // Disagreement: each sample against the sample of the photo nearest it
    // in direction at the same texel, so that the view dependence a light
    // field exists to store (a highlight moves little between neighbouring
    // views) does not count, while misregistration (a texel that lands on
    // different surface points in neighbouring photos) does.
    let (mut bad, mut all) = (0f64, 0f64);
    for (t, list) in s.samples.iter().enumerate() {
        if list.len() < 2 {
            continue;
        }
        let area = s.mesh.triangle_area(t);
        let [a, b, c] = s.mesh.corners(t);
        let centroid = (a + b + c) / 3.0;
        let dirs: Vec<glam::DVec3> = list
            .iter()
            .map(|x| (s.train[x.camera as usize].center() - centroid).normalize_or_zero())
            .collect();
        let n = texel_count(s.texels_per_side[t]) as usize;
        let per_texel = area / n.max(1) as f64;
        let luma = |x: &super::visibility::ViewSample, i: usize| {
            let c = x.colour[i];
            0.299 * c[0].to_f32() + 0.587 * c[1].to_f32() + 0.114 * c[2].to_f32()
        };
        for (k, x) in list.iter().enumerate() {
            let Some((j, _)) = dirs
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != k)
                .map(|(j, d)| (j, d.dot(dirs[k])))
                .max_by(|p, q| p.1.total_cmp(&q.1))
            else {
                continue;
            };
            let y = &list[j];
            for i in 0..n {
                if !(x.valid[i] && y.valid[i]) {
                    continue;
                }
                let (p, q) = (luma(x, i), luma(y, i));
                all += per_texel;
                if (p - q).abs() > (DISAGREE * p.max(q)).max(NOISE) {
                    bad += per_texel;
                }
            }
        }
    }
    Diagnosis {
        mesh_fit: None,
        exposure_log_spread: rms(luma.iter().map(|g| g.ln())),
        exposure_farthest: worst(capture, &luma, |g| g.ln().abs()),
        outline_px: rms(before.iter().copied()),
        outline_worst: worst(capture, &before, |x| x),
        pose_correction_px: rms(s.pose_fits.iter().map(|p| p.moved_px)),
        disagreeing_share: if all > 0.0 { bad / all } else { 0.0 },
    }
}

impl std::fmt::Display for Diagnosis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let list = |v: &[Named], unit: &str| {
            v.iter()
                .map(|n| format!("{} {:.3}{unit}", n.photo, n.value))
                .collect::<Vec<_>>()
                .join(", ")
        };
        if let Some(m) = &self.mesh_fit {
            writeln!(
                f,
                "mesh: its outline lies {:.2} px RMS off the masks; the encoder fits it to {:.2} px ({} → {} triangles), and the figures below are of the fitted mesh",
                m.before_px, m.after_px, m.triangles_before, m.triangles_after
            )?;
        }
        writeln!(
            f,
            "exposure: log gain spread {:.3} over the photos; farthest {}",
            self.exposure_log_spread,
            list(&self.exposure_farthest, "x")
        )?;
        writeln!(
            f,
            "silhouettes: the mesh's outline lies {:.2} px RMS off the masks (about 0.2 when the poses are right); worst {}; pose refinement moves the cameras {:.2} px RMS",
            self.outline_px,
            list(&self.outline_worst, " px"),
            self.pose_correction_px
        )?;
        write!(
            f,
            "disagreement: neighbouring photos differ by more than {:.0} % at {:.1} % of the sampled surface (after both remedies)",
            100.0 * DISAGREE,
            100.0 * self.disagreeing_share
        )
    }
}
