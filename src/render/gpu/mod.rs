//! The GPU renderer of the paper's §4 on wgpu: the decoded model's maps in
//! texture arrays (one per size group, one for the view maps), a depth
//! pre-pass, then additive draws of Eq. 8 per size group into a float target,
//! a few terms each ([`Renderer::set_terms_per_draw`]; one term per draw is
//! the paper's loop), resolved to linear RGB; the interpolation rules are the
//! spec's, the same as the CPU reference renderer's.
//!
//! No window or UI code lives here: the viewer and `lfm render` bring a
//! texture view. [`Headless`] is the offscreen path the tests and
//! `lfm render` use.

pub mod context;
mod error;
pub mod feed;
mod headless;
mod layout;
mod model;
mod pipelines;
mod readback;
pub mod renderer;
pub mod shaders;
mod upload;

pub use context::Context;
pub use error::GpuError;
pub use headless::Headless;
pub use model::GpuModel;
pub use readback::{FLOAT_TARGET, FloatTarget, read_texture};
pub use renderer::{Output, Renderer};
pub use upload::{GeometryData, TermUpload, pack_term};
/// The wgpu this renderer is built on, for callers that pass its types.
pub use wgpu;
