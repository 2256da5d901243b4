//! Error figures and reports: image PSNR of the held-back test views
//! rendered from a model (per term count) and from the unfactored field, and
//! the encoder's report table.
//!
//! Image PSNR is computed the usual way: on sRGB-encoded values in [0, 1],
//! mean squared error over the three channels of the pixels whose
//! ground-truth alpha exceeds 0.5 (all pixels when the photo has no alpha),
//! pooled over all test views; a pixel the renderer leaves empty counts as
//! black. PSNR = 10·log10(1 / MSE).

pub mod accuracy;
pub mod baselines;
pub mod plots;

use crate::capture::{Capture, CaptureError, linear_to_srgb};
use crate::encode::{Encoded, Options, TermsRule};
use crate::model::Truncated;
use crate::raycast::Bvh;
use crate::render::GBuffer;
use serde::Serialize;
use std::time::{Duration, Instant};

/// Squared error accumulated over pixels.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sse {
    /// Sum of squared errors.
    pub sum: f64,
    /// Number of values (pixels × 3).
    pub count: u64,
}

impl Sse {
    /// PSNR in dB for a peak of 1 (infinite for a perfect match, NaN when empty).
    pub fn psnr(&self) -> f64 {
        psnr(self.sum, self.count)
    }
}

/// 10·log10(1 / (sum / count)).
pub fn psnr(sum: f64, count: u64) -> f64 {
    if count == 0 {
        return f64::NAN;
    }
    let mse = sum / count as f64;
    if mse <= 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

/// Adds one rendered view's error against its photo.
pub fn image_sse(
    rendered: &[Option<[f32; 3]>],
    photo: &crate::capture::LinearImage,
    acc: &mut Sse,
) {
    for (r, p) in rendered.iter().zip(&photo.pixels) {
        if photo.has_alpha && p[3] <= 0.5 {
            continue;
        }
        let got = r.unwrap_or([0.0; 3]);
        for ch in 0..3 {
            let d = (linear_to_srgb(got[ch]) - linear_to_srgb(p[ch])) as f64;
            acc.sum += d * d;
        }
        acc.count += 3;
    }
}

/// Adds one view's SSIM (Wang et al. 2004: 11-tap Gaussian window, σ = 1.5,
/// C1 = 0.01², C2 = 0.03², on sRGB values per channel) averaged over the
/// pixels whose ground-truth alpha exceeds 0.5: `acc.sum` gets the SSIM sum,
/// `acc.count` the pixel-channels.
pub fn image_ssim(
    rendered: &[Option<[f32; 3]>],
    photo: &crate::capture::LinearImage,
    acc: &mut Sse,
) {
    let (w, h) = (photo.width as usize, photo.height as usize);
    let kernel: Vec<f32> = {
        let k: Vec<f32> = (-5..=5)
            .map(|i: i32| (-(i * i) as f32 / (2.0 * 1.5 * 1.5)).exp())
            .collect();
        let s: f32 = k.iter().sum();
        k.into_iter().map(|v| v / s).collect()
    };
    // One pass of the separable blur, along x or y, with the weights
    // renormalised at the border.
    let pass = |src: &[f32], along_x: bool| -> Vec<f32> {
        let mut out = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (pos, n) = if along_x { (x, w) } else { (y, h) };
                let (mut a, mut ws) = (0f32, 0f32);
                for (k, &kw) in kernel.iter().enumerate() {
                    let p = pos as i64 + k as i64 - 5;
                    if p >= 0 && (p as usize) < n {
                        let i = if along_x {
                            y * w + p as usize
                        } else {
                            p as usize * w + x
                        };
                        a += kw * src[i];
                        ws += kw;
                    }
                }
                out[y * w + x] = a / ws;
            }
        }
        out
    };
    let blur = |img: &[f32]| pass(&pass(img, true), false);
    let (c1, c2) = (0.01f32 * 0.01, 0.03f32 * 0.03);
    for ch in 0..3 {
        let x: Vec<f32> = rendered
            .iter()
            .map(|p| linear_to_srgb(p.map(|c| c[ch]).unwrap_or(0.0)))
            .collect();
        let y: Vec<f32> = photo.pixels.iter().map(|p| linear_to_srgb(p[ch])).collect();
        let xx: Vec<f32> = x.iter().map(|v| v * v).collect();
        let yy: Vec<f32> = y.iter().map(|v| v * v).collect();
        let xy: Vec<f32> = x.iter().zip(&y).map(|(a, b)| a * b).collect();
        let (mx, my, sxx, syy, sxy) = (blur(&x), blur(&y), blur(&xx), blur(&yy), blur(&xy));
        for i in 0..w * h {
            if photo.has_alpha && photo.pixels[i][3] <= 0.5 {
                continue;
            }
            let (vx, vy, cov) = (
                sxx[i] - mx[i] * mx[i],
                syy[i] - my[i] * my[i],
                sxy[i] - mx[i] * my[i],
            );
            let s = ((2.0 * mx[i] * my[i] + c1) * (2.0 * cov + c2))
                / ((mx[i] * mx[i] + my[i] * my[i] + c1) * (vx + vy + c2));
            acc.sum += s as f64;
            acc.count += 1;
        }
    }
}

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
    /// Time per stage.
    pub seconds: StageSeconds,
}

/// Renders the capture's test views from every report row and from the
/// unfactored field, and assembles the report.
pub fn report(capture: &Capture, enc: &Encoded, opts: &Options) -> Result<Report, CaptureError> {
    let t0 = Instant::now();
    let geom = &enc.model.geometry;
    let bvh = Bvh::new(&geom.positions, &geom.triangles);
    let rows = enc.row_terms.len();
    let mut raw_sse = Sse::default();
    let mut row_sse = vec![Sse::default(); rows];
    for cam in &capture.test {
        let photo = cam.load_image()?;
        let gb = GBuffer::new(geom, &bvh, cam);
        image_sse(&gb.shade(geom, &enc.raw), &photo, &mut raw_sse);
        for (k, terms) in enc.row_terms.iter().enumerate() {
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
            let t = &enc.row_terms[k];
            let (bytes_f32, bytes) = enc.model.map_bytes(|e| t[e]);
            let err = &enc.row_error[k];
            let mean_y = t.iter().map(|x| x[0] as f64).sum::<f64>() / t.len().max(1) as f64;
            TermRow {
                k: match opts.rule {
                    TermsRule::Psnr(_) => mean_y.ceil() as usize,
                    _ => enc.row_k[k],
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
        terms_rule: match opts.rule {
            TermsRule::Uniform => "uniform".into(),
            TermsRule::Brightness => "brightness".into(),
            TermsRule::Psnr(db) => format!("psnr={db}"),
        },
        view_res: geom.view_res,
        triangles: geom.triangles.len(),
        elements: geom.elements.len(),
        highlight_elements: enc.class.iter().filter(|&&c| c == 1).count(),
        split: format!(
            "highlight/shadow = the {:.0}% of elements whose mean Y (over their views' valid texels) lies farthest from the median",
            100.0 * crate::encode::HIGHLIGHT_SHARE
        ),
        test_views: capture.test.len(),
        raw_image_psnr_db: raw_sse.psnr(),
        terms,
        view_samples: enc.view_samples,
        part_views_tried: enc.part_views_tried,
        part_views_added: enc.part_views_added,
        seen_area_share: enc.seen_area_share,
        seconds: StageSeconds {
            setup: secs(enc.timings.setup),
            visibility: secs(enc.timings.visibility),
            view_resampling: secs(enc.timings.view_resampling),
            factoring: secs(enc.timings.factoring),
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
            "surface seen by the training photos: {:.1}% of its area",
            100.0 * self.seen_area_share
        )?;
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

/// Encodes a rendered view as 8-bit sRGB RGBA PNG bytes (alpha 0 where empty).
pub fn rendered_png(
    width: u32,
    height: u32,
    img: &[Option<[f32; 3]>],
) -> Result<Vec<u8>, image::ImageError> {
    let mut rgba = Vec::with_capacity(img.len() * 4);
    for p in img {
        match p {
            Some(c) => {
                rgba.extend(c.map(|v| (linear_to_srgb(v) * 255.0).round() as u8));
                rgba.push(255);
            }
            None => rgba.extend([0, 0, 0, 0]),
        }
    }
    crate::capture::write_png_rgba8(width, height, &rgba)
}

/// Renders the test views from the unfactored field and from the model at
/// K = 1..=rows into `(name, png bytes)` pairs: `r_000_raw.png`, `r_000_k1.png`, ….
pub fn render_test_views(
    capture: &Capture,
    enc: &Encoded,
) -> Result<Vec<(String, Vec<u8>)>, image::ImageError> {
    let geom = &enc.model.geometry;
    let bvh = Bvh::new(&geom.positions, &geom.triangles);
    let mut out = Vec::new();
    for cam in &capture.test {
        let gb = GBuffer::new(geom, &bvh, cam);
        out.push((
            format!("{}_raw.png", cam.name),
            rendered_png(cam.width, cam.height, &gb.shade(geom, &enc.raw))?,
        ));
        for (k, terms) in enc.row_terms.iter().enumerate() {
            let field = Truncated {
                model: &enc.model,
                terms,
            };
            let img = gb.shade(geom, &field);
            out.push((
                format!("{}_k{}.png", cam.name, k + 1),
                rendered_png(cam.width, cam.height, &img)?,
            ));
        }
    }
    Ok(out)
}

/// One row of `lfm eval`.
#[derive(Debug, Clone, Serialize)]
pub struct EvalRow {
    /// Terms used.
    pub k: usize,
    /// Image PSNR of the test views, dB.
    pub image_psnr_db: f64,
    /// Bytes of the archive prefix these terms need.
    pub bytes: u64,
}

/// Compression ratios of the archive.
#[derive(Debug, Clone, Serialize)]
pub struct Ratios {
    /// Against the resampled light field at 8-bit RGB per texel per view cell.
    pub raw_resampled: f64,
    /// Against the training photos at 8-bit RGB.
    pub photos: f64,
}

/// What `lfm eval` reports (the encoder report's keys where they apply).
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// The unfactored bound needs the encoder's samples, not in an archive.
    pub raw_image_psnr_db: Option<f64>,
    /// One row per term count.
    pub terms: Vec<EvalRow>,
    /// Bytes of the prefix the largest row needs.
    pub bytes_total: u64,
    /// Ratios at that prefix.
    pub compression_ratio: Ratios,
    /// Test views compared.
    pub test_views: usize,
}

/// Image PSNR of the capture's test views for K = 1..=model's terms, with
/// the prefix bytes each K needs (`prefix_bytes[k-1]`).
pub fn eval_model(
    capture: &Capture,
    model: &crate::model::Model,
    prefix_bytes: &[u64],
    manifest: Option<&crate::archive::Manifest>,
) -> Result<EvalReport, CaptureError> {
    let geom = &model.geometry;
    let bvh = Bvh::new(&geom.positions, &geom.triangles);
    // Without a complete term the model still renders (as background):
    // one row, K = 0, so that a geometry-only prefix has a figure too.
    let ks: Vec<usize> = if prefix_bytes.is_empty() {
        vec![0]
    } else {
        (1..=prefix_bytes.len()).collect()
    };
    let kmax = ks.len();
    let rows: Vec<Vec<[usize; 3]>> = ks
        .iter()
        .map(|&k| vec![[k; 3]; geom.elements.len()])
        .collect();
    let mut sse = vec![Sse::default(); kmax];
    for cam in &capture.test {
        let photo = cam.load_image()?;
        let gb = GBuffer::new(geom, &bvh, cam);
        for (k, terms) in rows.iter().enumerate() {
            image_sse(
                &gb.shade(geom, &Truncated { model, terms }),
                &photo,
                &mut sse[k],
            );
        }
    }
    let bytes_total = prefix_bytes.last().copied().unwrap_or(0);
    let ratio = |n: u64| {
        if bytes_total > 0 {
            n as f64 / bytes_total as f64
        } else {
            f64::NAN
        }
    };
    Ok(EvalReport {
        raw_image_psnr_db: None,
        terms: (0..kmax)
            .map(|k| EvalRow {
                k: ks[k],
                image_psnr_db: sse[k].psnr(),
                bytes: prefix_bytes.get(k).copied().unwrap_or(0),
            })
            .collect(),
        bytes_total,
        compression_ratio: Ratios {
            raw_resampled: ratio(manifest.map(|m| m.raw_resampled_bytes).unwrap_or(0)),
            photos: ratio(manifest.map(|m| m.photo_bytes).unwrap_or(0)),
        },
        test_views: capture.test.len(),
    })
}

impl std::fmt::Display for EvalReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "{:>3} {:>12} {:>12}", "K", "image PSNR", "bytes")?;
        for r in &self.terms {
            writeln!(f, "{:>3} {:>9.2} dB {:>12}", r.k, r.image_psnr_db, r.bytes)?;
        }
        write!(
            f,
            "{} bytes; compression {:.1}:1 against the resampled light field (8-bit RGB), {:.1}:1 against the training photos; {} test views",
            self.bytes_total,
            self.compression_ratio.raw_resampled,
            self.compression_ratio.photos,
            self.test_views
        )
    }
}
