//! The accuracy bench's results and their text forms (`results.csv`,
//! `report.md`): apart from the bench so that the plots read them without
//! importing the bench that draws the plots.

use serde::Serialize;

/// One result row (a variant at one K, or a baseline with k = 0).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Row {
    /// Variant or baseline name.
    pub variant: String,
    /// Terms (0 for baselines).
    pub k: usize,
    /// Mean luma terms per element.
    pub mean_y_terms: f64,
    /// Image PSNR of the test views, dB.
    pub image_psnr_db: f64,
    /// Mean SSIM over object pixels.
    pub ssim: f64,
    /// Approximation PSNR, normal elements (NaN for baselines).
    pub approx_psnr_normal_db: f64,
    /// Approximation PSNR, highlight/shadow elements.
    pub approx_psnr_highlight_db: f64,
    /// Bytes: 8-bit maps (variants), one texture (texture), the photos'
    /// files with the mesh (ulr), the photos through a codec with the mesh
    /// (ulr-CODEC-qQ).
    pub bytes: u64,
    /// Resampled light field at 8-bit RGB over `bytes`.
    pub compression_ratio: f64,
    /// Bytes of the archive `lfm encode` would write for the variant (zstd,
    /// its quantisation floor), up to the end of term K: what a reader
    /// fetches for K terms (0 for baselines).
    pub archive_bytes: u64,
    /// Encode seconds to this row's K: shared sampling plus this variant's
    /// view resampling and the factoring this K needs (see
    /// [`crate::encode::Timings::row_factoring_seconds`]).
    pub encode_seconds: f64,
    /// Of which: view resampling (Delaunay, part-visible test), seconds.
    pub view_resampling_seconds: f64,
    /// Of which: matrices and factoring, seconds.
    pub factoring_seconds: f64,
    /// CPU shading time per test view, ms.
    pub render_ms_per_frame: f64,
}

/// The whole bench.
#[derive(Debug, Clone, Serialize)]
pub struct Accuracy {
    /// All rows.
    pub rows: Vec<Row>,
    /// Unfactored image PSNR per variant.
    pub raw_image_psnr_db: Vec<(String, f64)>,
    /// Seconds of the shared visibility and resampling pass.
    pub sampling_seconds: f64,
    /// Test views scored.
    pub test_views: usize,
    /// Quick mode.
    pub quick: bool,
    /// What the bench left out, and why (a codec's tools missing).
    pub notes: Vec<String>,
}

impl Accuracy {
    /// `results.csv`.
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "variant,k,mean_y_terms,image_psnr_db,ssim,approx_psnr_normal_db,approx_psnr_highlight_db,bytes,compression_ratio,archive_bytes,encode_seconds,view_resampling_seconds,factoring_seconds,render_ms_per_frame\n",
        );
        for r in &self.rows {
            let f = |v: f64| {
                if v.is_finite() {
                    format!("{v:.4}")
                } else {
                    String::new()
                }
            };
            s += &format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                r.variant,
                r.k,
                f(r.mean_y_terms),
                f(r.image_psnr_db),
                f(r.ssim),
                f(r.approx_psnr_normal_db),
                f(r.approx_psnr_highlight_db),
                r.bytes,
                f(r.compression_ratio),
                r.archive_bytes,
                f(r.encode_seconds),
                f(r.view_resampling_seconds),
                f(r.factoring_seconds),
                f(r.render_ms_per_frame)
            );
        }
        s
    }

    /// `report.md`: all rows, the paper's Table 1 layout, the unfactored bounds.
    pub fn markdown(&self) -> String {
        let mut s = String::from("# Accuracy against cost\n\n");
        s += &format!(
            "{} test views{}; shared visibility and surface resampling {:.1} s (included in each variant's encode time; factoring time in `results.csv`). Bytes are the maps at 8 bits (variants), one 8-bit texture (texture), the photos' samples on the texels as f16 RGB (texel-lumigraph: a ceiling, not a file), the photos' files as the capture stores them (ulr) or the photos through an image codec at a quality (ulr-avif-q50: AVIF at 50), with the mesh's geometry chunk for both lumigraphs; archive bytes are what a reader fetches: the archive up to term K, or the lumigraph's files.\n\n",
            self.test_views,
            if self.quick { " (quick mode)" } else { "" },
            self.sampling_seconds
        );
        for n in &self.notes {
            s += &format!("Note: {n}.\n\n");
        }
        s += "| variant | K | mean Y terms | image PSNR (dB) | SSIM | approx. normal (dB) | approx. highlight (dB) | bytes | ratio | archive bytes | encode (s) | render (ms/frame) |\n";
        s += "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
        let f = |v: f64| {
            if v.is_finite() {
                format!("{v:.2}")
            } else {
                "–".into()
            }
        };
        for r in &self.rows {
            s += &format!(
                "| {} | {} | {} | {} | {:.4} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.variant,
                r.k,
                f(r.mean_y_terms),
                f(r.image_psnr_db),
                r.ssim,
                f(r.approx_psnr_normal_db),
                f(r.approx_psnr_highlight_db),
                r.bytes,
                f(r.compression_ratio),
                r.archive_bytes,
                f(r.encode_seconds),
                f(r.render_ms_per_frame)
            );
        }
        s += "\n## Unfactored bound (image PSNR of the resampled field)\n\n";
        for (v, p) in &self.raw_image_psnr_db {
            s += &format!("- {v}: {p:.2} dB\n");
        }
        s += "\n## The paper's Table 1, on this capture\n\nApproximation PSNR (dB); highlight/shadow = the quarter of elements whose mean Y lies farthest from the median.\n\n";
        s += "| K | normal area | highlight area, uniform | highlight area, non-uniform |\n| ---: | ---: | ---: | ---: |\n";
        let find = |v: &str, k: usize| self.rows.iter().find(|r| r.variant == v && r.k == k);
        for k in 1..=6 {
            if let (Some(u), Some(b)) = (find("edge-uniform", k), find("edge-brightness", k)) {
                s += &format!(
                    "| {k} | {} | {} | {} |\n",
                    f(u.approx_psnr_normal_db),
                    f(u.approx_psnr_highlight_db),
                    f(b.approx_psnr_highlight_db)
                );
            }
        }
        s += "\n![rate-distortion](rate_distortion.png)\n\n![PSNR against encode time](psnr_vs_encode_time.png)\n";
        s += "\n`contact.png`: a test view per K (edge, uniform) and the baselines beside the ground truth, error heat maps below (|error| × 4). `fig5.png`: the paper's Fig. 5 comparison, edge against vertex partition at two terms.\n";
        s
    }
}
