//! What an encode produces: the model, and a report with the unfactored field, per-element
//! classes and term counts, the report rows' bookkeeping, stage times.

use super::{ElementClass, RawField};
use crate::model::Model;
use std::time::Duration;

/// Wall time per stage.
#[derive(Debug, Clone, Default)]
pub struct Timings {
    /// Size classes and element construction.
    pub setup: Duration,
    /// ID/depth buffers, K and texel sampling (all photos).
    pub visibility: Duration,
    /// Delaunay view resampling and the part-visible test.
    pub view_resampling: Duration,
    /// Matrix assembly and power iteration.
    pub factoring: Duration,
    /// Wall seconds of `factoring` that report row k needed: the wall time in
    /// proportion to the thread time spent on assembly and on the terms up to
    /// that row's (measured per element and term; the threads share out
    /// elements evenly, so the proportion carries over to wall time).
    pub row_factoring_seconds: Vec<f64>,
    /// The fit of the surface maps through the renderer.
    pub refit: Duration,
}

/// Approximation error of one report row, summed over elements.
#[derive(Debug, Clone, Default)]
pub struct RowError {
    /// Sum of squared RGB errors over valid entries, normal elements.
    pub sse_normal: f64,
    /// Valid entries × 3 channels, normal elements.
    pub n_normal: u64,
    /// Sum of squared errors, highlight/shadow elements.
    pub sse_highlight: f64,
    /// Entries × 3, highlight/shadow elements.
    pub n_highlight: u64,
}

/// Everything an encode produces: the model, and the report of how it was made.
pub struct Encoded {
    /// The model, with the rule's terms at K = `options.terms.k`.
    pub model: Model,
    /// What the report and the accuracy bench show of the encode.
    pub report: EncodeReport,
}

/// How an encode went: the unfactored field it factored, per-element
/// classes and terms, the report rows' bookkeeping, stage times, counts.
pub struct EncodeReport {
    /// The fit through the renderer: its objective per term and iteration.
    pub refit: super::RefitTrace,
    /// The unfactored resampled light field, for the upper-bound render
    /// (an encode in one part only: parts keep no samples).
    pub raw: Option<RawField>,
    /// Per element, its brightness class.
    pub class: Vec<ElementClass>,
    /// Per element, the Y terms factored (the PSNR rule's choice under that rule).
    pub psnr_terms: Vec<usize>,
    /// Report rows K = 1..=terms: per-element term counts.
    pub row_terms: Vec<Vec<[usize; 3]>>,
    /// The K each report row stands for.
    pub row_k: Vec<usize>,
    /// Report rows: approximation error.
    pub row_error: Vec<RowError>,
    /// Stage times.
    pub timings: Timings,
    /// Texel samples kept (triangle × view pairs).
    pub view_samples: usize,
    /// Part-visible views that the Eq. 5 test added.
    pub part_views_added: usize,
    /// Part-visible views tried.
    pub part_views_tried: usize,
    /// The share of the mesh's area that at least one training photo sees.
    pub seen_area_share: f64,
    /// Triangles that photos see from behind, given a back side.
    pub back_sides: usize,
    /// Per training photo, the exposure gain per channel divided out of its
    /// samples (empty unless `SampleOptions::exposure`).
    pub exposure_gains: Vec<[f32; 3]>,
    /// Per training photo, what the pose refinement did (empty without it).
    pub pose_fits: Vec<crate::encode::PoseCorrection>,
}
