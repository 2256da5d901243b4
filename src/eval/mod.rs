//! Error figures of a model against photos: image PSNR and SSIM of the
//! held-back test views rendered from a model, per term count (`lfm eval`).
//! The encoder's report and the accuracy bench, which need the encoder's
//! internals, are in `bench`.
//!
//! Image PSNR is computed the usual way: on sRGB-encoded values in [0, 1],
//! mean squared error over the three channels of the pixels whose
//! ground-truth alpha exceeds 0.5 (all pixels when the photo has no alpha),
//! pooled over all test views; a pixel the renderer leaves empty counts as
//! black. PSNR = 10·log10(1 / MSE).

use crate::capture::Photo;
use crate::capture::{Capture, CaptureError, linear_to_srgb};
use crate::model::Truncated;
use crate::raycast::Bvh;
use crate::render::GBuffer;
use serde::Serialize;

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

/// Image PSNR of the capture's test views for each row (K, the prefix bytes
/// that K needs). K = 0 renders the coarse level, or without one the
/// geometry alone, as background.
pub fn eval_model(
    capture: &Capture,
    model: &crate::model::Model,
    rows: &[(usize, u64)],
    manifest: Option<&crate::archive::Manifest>,
) -> Result<EvalReport, CaptureError> {
    let geom = &model.geometry;
    let bvh = Bvh::new(&geom.positions, &geom.triangles);
    let ks: Vec<usize> = rows.iter().map(|r| r.0).collect();
    let kmax = ks.len();
    let terms_per_row: Vec<Vec<[usize; 3]>> = ks
        .iter()
        .map(|&k| vec![[k; 3]; geom.elements.len()])
        .collect();
    let mut sse = vec![Sse::default(); kmax];
    for cam in &capture.test {
        let photo = cam.load_image()?;
        let gb = GBuffer::new(geom, &bvh, cam);
        for (k, terms) in terms_per_row.iter().enumerate() {
            // K = 0 shows the coarse level where the archive has one.
            let img = if ks[k] == 0 && !model.coarse.is_empty() {
                gb.shade_coarse(geom, &model.coarse)
            } else {
                gb.shade(geom, &Truncated { model, terms })
            };
            image_sse(&img, &photo, &mut sse[k]);
        }
    }
    let bytes_total = rows.last().map_or(0, |r| r.1);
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
                bytes: rows[k].1,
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
