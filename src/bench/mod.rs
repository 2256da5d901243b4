//! What accuracy costs: the encoder's report (image PSNR of the test views
//! per K beside the unfactored bound, approximation PSNR, bytes, time per
//! stage), the accuracy bench (encoder variants and two baselines), and
//! their images and plots. Error figures themselves come from `eval`.
//!
//! `report` is `lfm encode --report`; `accuracy` the bench, with
//! `baselines`, `photo_codecs` (the photos through AVIF, WebP, JPEG), `results` (its table) and
//! `plots`; `error` what stops them.

pub mod accuracy;
mod baselines;
mod error;
mod photo_codecs;
mod plots;
mod report;
mod results;

pub use error::{BenchError, Result};
pub(crate) use report::png;
pub use report::{PhotoGain, PhotoPose, Report, StageSeconds, TermRow, render_test_views, report};
pub use results::{Accuracy, Row};
