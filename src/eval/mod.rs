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
//!
//! `metrics` holds the figures of one image (squared error, PSNR, SSIM);
//! `report` renders a model's test views and tabulates them per K.

mod metrics;
mod report;

pub use metrics::{Sse, image_sse, image_ssim, psnr};
pub use report::{EvalReport, EvalRow, Ratios, eval_model};
