//! The encoder's report: per K, image PSNR of the test views beside the
//! unfactored bound, approximation PSNR, bytes and time per stage.

use super::{BenchError, Result};
use crate::capture::Capture;
use crate::capture::Photo;
use crate::encode::{Encoded, Options, TermsRule};
use crate::eval::{Sse, image_sse, psnr};
use crate::model::Truncated;
use crate::png::rendered_png;
use crate::raycast::Bvh;
use crate::render::GBuffer;
use serde::Serialize;
use std::time::{Duration, Instant};

/// One row of the report: K terms (or mean K under a non-uniform rule).
#[derive(Debug, Clone, Serialize)]
pub struct TermRow {
    /// K.
    pub k: usize,
    /// Mean Y terms per element.
    pub mean_y_terms: f64,
    /// Image PSNR of the test views, dB.
    pub image_psnr_db: f64,
    /// Approximation PSNR over normal elements, dB.
    pub approx_psnr_normal_db: f64,
    /// Approximation PSNR over highlight/shadow elements, dB.
    pub approx_psnr_highlight_db: f64,
    /// Map bytes at 8 bits per value plus a scale and bias per map.
    pub bytes: u64,
    /// Map bytes as 32-bit floats.
    pub bytes_f32: u64,
}

/// Seconds per stage.
#[derive(Debug, Clone, Serialize)]
pub struct StageSeconds {
    /// Size classes, elements, BVH.
    pub setup: f64,
    /// ID/depth buffers, K, texel sampling.
    pub visibility: f64,
    /// Delaunay view resampling.
    pub view_resampling: f64,
    /// Matrices and power iteration.
    pub factoring: f64,
    /// Rendering and comparing the test views.
    pub evaluation: f64,
}

/// The encoder's report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Partition used.
    pub partition: String,
    /// Terms rule used.
    pub terms_rule: String,
    /// View map resolution.
    pub view_res: u32,
    /// Triangles.
    pub triangles: usize,
    /// Partition elements.
    pub elements: usize,
    /// Elements counted as highlight/shadow.
    pub highlight_elements: usize,
    /// How the highlight/shadow split was made.
    pub split: String,
    /// Test views compared.
    pub test_views: usize,
    /// Image PSNR of the unfactored resampled field: the bound factoring approaches.
    pub raw_image_psnr_db: f64,
    /// One row per K.
    pub terms: Vec<TermRow>,
    /// Triangle × view sample sets kept.
    pub view_samples: usize,
    /// Part-visible views tried and added by the Eq. 5 test.
    pub part_views_tried: usize,
    /// Part-visible views added.
    pub part_views_added: usize,
    /// The share of the mesh's area that some training photo sees.
    pub seen_area_share: f64,
    /// Triangles that photos see from behind, given a back side.
    pub back_sides: usize,
    /// Per training photo, the exposure gain divided out (empty unless the
    /// encode compensated exposure).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub exposure: Vec<PhotoGain>,
    /// Per training photo, the pose refinement's correction (empty unless
    /// the encode refined poses).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub poses: Vec<PhotoPose>,
    /// Time per stage.
    pub seconds: StageSeconds,
}

/// One training photo's estimated exposure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhotoGain {
    /// The photo's name.
    pub photo: String,
    /// Linear gain per channel (R, G, B) relative to the capture's
    /// geometric mean.
    pub gain: [f32; 3],
}

/// One training photo's pose refinement.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhotoPose {
    /// The photo's name.
    pub photo: String,
    /// RMS image motion of the mesh's vertices from the given to the refined
    /// pose, in pixels.
    pub moved_px: f64,
    /// RMS distance of the mesh's outline to the mask's contour before, in pixels.
    pub outline_before_px: f64,
    /// The same after.
    pub outline_after_px: f64,
}

/// Renders the capture's test views from every report row and from the
/// unfactored field, and assembles the report.
pub fn report(capture: &Capture, enc: &Encoded, opts: &Options) -> Result<Report> {
    let t0 = Instant::now();
    let geom = &enc.model.geometry;
    let bvh = Bvh::new(&geom.positions, &geom.triangles);
    let rows = enc.report.row_terms.len();
    let mut raw_sse = Sse::default();
    let mut row_sse = vec![Sse::default(); rows];
    for cam in &capture.test {
        let photo = cam.load_image()?;
        let gb = GBuffer::new(geom, &bvh, cam);
        image_sse(
            &gb.shade(
                geom,
                enc.report
                    .raw
                    .as_ref()
                    .expect("a whole encode keeps its field"),
            ),
            &photo,
            &mut raw_sse,
        );
        for (k, terms) in enc.report.row_terms.iter().enumerate() {
            let field = Truncated {
                model: &enc.model,
                terms,
            };
            image_sse(&gb.shade(geom, &field), &photo, &mut row_sse[k]);
        }
    }
    let evaluation = t0.elapsed();
    let terms = (0..rows)
        .map(|k| {
            let t = &enc.report.row_terms[k];
            let (bytes_f32, bytes) = enc.model.map_bytes(|e| t[e]);
            let err = &enc.report.row_error[k];
            let mean_y = t.iter().map(|x| x[0] as f64).sum::<f64>() / t.len().max(1) as f64;
            TermRow {
                k: match opts.terms.rule {
                    TermsRule::Psnr(_) => mean_y.ceil() as usize,
                    _ => enc.report.row_k[k],
                },
                mean_y_terms: mean_y,
                image_psnr_db: row_sse[k].psnr(),
                approx_psnr_normal_db: psnr(err.sse_normal, err.n_normal),
                approx_psnr_highlight_db: psnr(err.sse_highlight, err.n_highlight),
                bytes,
                bytes_f32,
            }
        })
        .collect();
    let secs = |d: Duration| d.as_secs_f64();
    Ok(Report {
        partition: format!("{:?}", geom.partition).to_lowercase(),
        terms_rule: match opts.terms.rule {
            TermsRule::Uniform => "uniform".into(),
            TermsRule::Brightness => "brightness".into(),
            TermsRule::Psnr(db) => format!("psnr={db}"),
        },
        view_res: geom.view_res,
        triangles: geom.triangles.len(),
        elements: geom.elements.len(),
        highlight_elements: enc
            .report
            .class
            .iter()
            .filter(|&&c| c == crate::encode::ElementClass::HighlightOrShadow)
            .count(),
        split: format!(
            "highlight/shadow = the {:.0}% of elements whose mean Y (over their views' valid texels) lies farthest from the median",
            100.0 * crate::encode::HIGHLIGHT_SHARE
        ),
        test_views: capture.test.len(),
        raw_image_psnr_db: raw_sse.psnr(),
        terms,
        view_samples: enc.report.view_samples,
        part_views_tried: enc.report.part_views_tried,
        part_views_added: enc.report.part_views_added,
        seen_area_share: enc.report.seen_area_share,
        back_sides: enc.report.back_sides,
        exposure: capture
            .train
            .iter()
            .zip(&enc.report.exposure_gains)
            .map(|(c, &gain)| PhotoGain {
                photo: c.name.clone(),
                gain,
            })
            .collect(),
        poses: capture
            .train
            .iter()
            .zip(&enc.report.pose_fits)
            .map(|(c, p)| PhotoPose {
                photo: c.name.clone(),
                moved_px: p.moved_px,
                outline_before_px: p.outline_before_px,
                outline_after_px: p.outline_after_px,
            })
            .collect(),
        seconds: StageSeconds {
            setup: secs(enc.report.timings.setup),
            visibility: secs(enc.report.timings.visibility),
            view_resampling: secs(enc.report.timings.view_resampling),
            factoring: secs(enc.report.timings.factoring),
            evaluation: secs(evaluation),
        },
    })
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} partition, {} terms, {}x{} view maps; {} triangles, {} elements ({} highlight/shadow)",
            self.partition,
            self.terms_rule,
            self.view_res,
            self.view_res,
            self.triangles,
            self.elements,
            self.highlight_elements
        )?;
        writeln!(f, "split: {}", self.split)?;
        writeln!(
            f,
            "surface seen by the training photos: {:.1}% of its area; {} triangles seen from behind got a back side",
            100.0 * self.seen_area_share,
            self.back_sides
        )?;
        if !self.poses.is_empty() {
            let n = self.poses.len() as f64;
            let q = |f: &dyn Fn(&PhotoPose) -> f64| {
                (self.poses.iter().map(|p| f(p).powi(2)).sum::<f64>() / n).sqrt()
            };
            let mut far: Vec<&PhotoPose> = self.poses.iter().collect();
            far.sort_by(|a, b| b.moved_px.total_cmp(&a.moved_px));
            let list: Vec<String> = far
                .iter()
                .take(3)
                .map(|p| format!("{} {:.2} px", p.photo, p.moved_px))
                .collect();
            writeln!(
                f,
                "poses refined: moved {:.2} px RMS, most {}; outline to mask {:.2} -> {:.2} px RMS",
                q(&|p| p.moved_px),
                list.join(", "),
                q(&|p| p.outline_before_px),
                q(&|p| p.outline_after_px)
            )?;
        }
        if !self.exposure.is_empty() {
            let luma = |g: &[f32; 3]| (0.299 * g[0] + 0.587 * g[1] + 0.114 * g[2]) as f64;
            let n = self.exposure.len() as f64;
            let spread = (self
                .exposure
                .iter()
                .map(|p| luma(&p.gain).ln().powi(2))
                .sum::<f64>()
                / n)
                .sqrt();
            let mut far: Vec<&PhotoGain> = self.exposure.iter().collect();
            far.sort_by(|a, b| {
                luma(&b.gain)
                    .ln()
                    .abs()
                    .total_cmp(&luma(&a.gain).ln().abs())
            });
            let list: Vec<String> = far
                .iter()
                .take(3)
                .map(|p| format!("{} x{:.3}", p.photo, luma(&p.gain)))
                .collect();
            writeln!(
                f,
                "exposure compensated: log gain RMS {spread:.3} over {} photos; farthest {}",
                self.exposure.len(),
                list.join(", ")
            )?;
        }
        writeln!(
            f,
            "{:>3} {:>7} {:>12} {:>14} {:>17} {:>12} {:>12}",
            "K",
            "mean Y",
            "image PSNR",
            "approx normal",
            "approx highlight",
            "bytes 8-bit",
            "bytes f32"
        )?;
        for r in &self.terms {
            writeln!(
                f,
                "{:>3} {:>7.2} {:>9.2} dB {:>11.2} dB {:>14.2} dB {:>12} {:>12}",
                r.k,
                r.mean_y_terms,
                r.image_psnr_db,
                r.approx_psnr_normal_db,
                r.approx_psnr_highlight_db,
                r.bytes,
                r.bytes_f32
            )?;
        }
        writeln!(
            f,
            "unfactored resampled field: image PSNR {:.2} dB over {} test views",
            self.raw_image_psnr_db, self.test_views
        )?;
        writeln!(
            f,
            "{} view samples; part-visible views: {} tried, {} added",
            self.view_samples, self.part_views_tried, self.part_views_added
        )?;
        let s = &self.seconds;
        write!(
            f,
            "seconds: setup {:.2}, visibility {:.2}, view resampling {:.2}, factoring {:.2}, evaluation {:.2}",
            s.setup, s.visibility, s.view_resampling, s.factoring, s.evaluation
        )
    }
}

/// Renders the test views from the unfactored field and from the model at
/// K = 1..=rows into `(name, png bytes)` pairs: `r_000_raw.png`, `r_000_k1.png`, ….
pub fn render_test_views(capture: &Capture, enc: &Encoded) -> Result<Vec<(String, Vec<u8>)>> {
    let geom = &enc.model.geometry;
    let bvh = Bvh::new(&geom.positions, &geom.triangles);
    let mut out = Vec::new();
    for cam in &capture.test {
        let gb = GBuffer::new(geom, &bvh, cam);
        out.push((
            format!("{}_raw.png", cam.name),
            png(
                &format!("{}_raw.png", cam.name),
                rendered_png(
                    cam.width,
                    cam.height,
                    &gb.shade(
                        geom,
                        enc.report
                            .raw
                            .as_ref()
                            .expect("a whole encode keeps its field"),
                    ),
                ),
            )?,
        ));
        for (k, terms) in enc.report.row_terms.iter().enumerate() {
            let field = Truncated {
                model: &enc.model,
                terms,
            };
            let img = gb.shade(geom, &field);
            out.push((
                format!("{}_k{}.png", cam.name, k + 1),
                png(
                    &format!("{}_k{}.png", cam.name, k + 1),
                    rendered_png(cam.width, cam.height, &img),
                )?,
            ));
        }
    }
    Ok(out)
}

/// Names a PNG encoding failure.
pub(crate) fn png(
    name: &str,
    r: std::result::Result<Vec<u8>, image::ImageError>,
) -> Result<Vec<u8>> {
    r.map_err(|source| BenchError::Image {
        name: name.to_string(),
        source,
    })
}
