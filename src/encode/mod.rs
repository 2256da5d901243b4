//! The encoder: capture → visibility → surface resampling → partition → view
//! resampling → non-uniform factoring → [`Model`].
//!
//! Before them `mesh_fit` fits an approximate mesh to the photos' masks
//! (`with_fitted_mesh`, which the command line applies first). Stages, each
//! in its own file: [`sides`] (back sides for the triangles of
//! an open mesh that photos see from behind), [`visibility`] (ID/depth buffers, K,
//! validity, bilinear texel samples), [`partition`] (edge or vertex weights,
//! local frames), [`views`] (Delaunay view resampling), [`factor`] (power
//! iteration). `sample` chooses size classes and samples the photos;
//! `pipeline` runs the later stages in order, in parallel over elements,
//! and `coarse` makes the coarse level; `options` and `encoded` hold what
//! goes in and comes out.

mod coarse;
mod codebook;
mod diagnose;
mod element;
mod encoded;
mod error;
mod exposure;
pub mod factor;
mod mesh_fit;
mod options;
pub mod partition;
mod parts;
mod pipeline;
mod poses;
mod progress;
mod raw;
mod refit;
mod rng;
mod sample;
mod sides;
mod spill;
mod view_resample;
pub mod views;
pub mod visibility;

pub use diagnose::{DISAGREE, Diagnosis, MeshFitted, Named, diagnose};
pub use encoded::{EncodeReport, Encoded, RowError, Timings};
pub use error::{EncodeError, Result};
pub use mesh_fit::{FIT_ABOVE_PX, MeshFit, fit_mesh, with_fitted_mesh};
pub use options::{
    BACK_SIDE_TERMS, ElementClass, FactorOptions, Factoring, HIGHLIGHT_SHARE, Options,
    RefitOptions, SEEN_SHARE_WARNING, SampleOptions, StoreOptions, TermOptions, TermsRule,
    TexelRule, ViewOptions,
};
pub use parts::{
    Bounded, PartHeader, SURVEY_FILE, Shard, capture_digest, encode_batches, encode_bounded,
    encode_shard, merge, on_threads, options_digest, part_name, read_header, sampling_threads,
    threads_within, whole_encode_bytes, write_part, write_survey,
};
pub use pipeline::{encode, encode_sampled};
pub use raw::RawField;
pub use refit::{INSIDE_ALPHA, RefitTrace};
pub use sample::{PoseCorrection, Sampled, sample};
pub use spill::{SpilledMaps, Streamed};
