//! `lfm eval`: a model's test views rendered per K, and their figures.

use super::{Sse, image_sse};
use crate::capture::{Capture, CaptureError, Photo};
use crate::model::Truncated;
use crate::raycast::Bvh;
use crate::render::GBuffer;
use serde::Serialize;

/// One row of `lfm eval`.
#[derive(Debug, Clone, Serialize)]
pub struct EvalRow {
    /// Terms used.
    pub k: usize,
    /// Image PSNR of the test views, dB.
    pub image_psnr_db: f64,
    /// Bytes of the archive prefix these terms need.
    pub bytes: u64,
    /// The training photos' files against those bytes (`photo_file_bytes / bytes`).
    pub ratio_photo_files: f64,
}

/// Compression ratios of the archive.
#[derive(Debug, Clone, Serialize)]
pub struct Ratios {
    /// Against the resampled light field at 8-bit RGB per texel per view cell.
    pub raw_resampled: f64,
    /// Against the training photos' raw pixels at 8-bit RGB.
    pub photos: f64,
    /// Against the training photos' files as the capture stores them (PNG,
    /// JPEG, …): what a user would otherwise ship.
    pub photo_files: f64,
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
    /// Bytes of the training photos' files.
    pub photo_file_bytes: u64,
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
    let photo_file_bytes = capture.train_photo_bytes()?;
    let over = |n: u64, d: u64| if d > 0 { n as f64 / d as f64 } else { f64::NAN };
    let ratio = |n: u64| over(n, bytes_total);
    Ok(EvalReport {
        raw_image_psnr_db: None,
        terms: (0..kmax)
            .map(|k| EvalRow {
                k: ks[k],
                image_psnr_db: sse[k].psnr(),
                bytes: rows[k].1,
                ratio_photo_files: over(photo_file_bytes, rows[k].1),
            })
            .collect(),
        bytes_total,
        compression_ratio: Ratios {
            raw_resampled: ratio(manifest.map(|m| m.raw_resampled_bytes).unwrap_or(0)),
            photos: ratio(manifest.map(|m| m.photo_bytes).unwrap_or(0)),
            photo_files: ratio(photo_file_bytes),
        },
        photo_file_bytes,
        test_views: capture.test.len(),
    })
}

impl std::fmt::Display for EvalReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{:>3} {:>12} {:>12} {:>13}",
            "K", "image PSNR", "bytes", "photo files"
        )?;
        for r in &self.terms {
            writeln!(
                f,
                "{:>3} {:>9.2} dB {:>12} {:>11.1}:1",
                r.k, r.image_psnr_db, r.bytes, r.ratio_photo_files
            )?;
        }
        write!(
            f,
            "{} bytes; {:.1}:1 against the training photos' files ({} bytes), {:.1}:1 against their raw 8-bit RGB pixels, {:.1}:1 against the resampled light field (8-bit RGB); {} test views",
            self.bytes_total,
            self.compression_ratio.photo_files,
            self.photo_file_bytes,
            self.compression_ratio.photos,
            self.compression_ratio.raw_resampled,
            self.test_views
        )
    }
}
