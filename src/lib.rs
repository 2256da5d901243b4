//! lfm: edge-based non-uniform light field mapping.
//!
//! The crate is laid out one module per pipeline stage, and data only flows
//! forward (`docs/architecture.md` has the map): [`capture`] reads meshes,
//! cameras and photos; [`simulate`] renders a synthetic capture with exactly
//! the effects a scene file names; [`encode`] turns a capture into a
//! [`model::Model`]; [`archive`] writes, reads and validates the progressive
//! archive, [`client`] fetches it (files, HTTP ranges, the stream) by the
//! URL scheme in [`routes`]; [`render`] holds the renderers; [`eval`]
//! measures a model's error against photos; [`mod@bench`] is the encoder's report
//! and the accuracy bench; [`serve`] is `lfm-serve`.
//!
//! The public API, for the clients and downstream tools (every public
//! module is named here; `tests/layering.rs` checks that none is missing):
//! - reading: [`capture::Capture::open`], [`capture::Photo`], [`capture::CaptureInfo`],
//!   the camera readers [`capture::nerf`], [`capture::colmap`],
//!   [`capture::metashape`] and [`capture::realitycapture`];
//! - the model, [`model`]: [`model::Model`], [`model::Geometry`], [`model::Camera`],
//!   [`model::Truncated`] and the lattice helpers the renderers share;
//! - encoding: [`encode::encode`] with [`encode::Options`], or
//!   [`encode::sample`] then [`encode::encode_sampled`] to share sampling;
//!   the stage modules [`encode::factor`], [`encode::partition`],
//!   [`encode::views`] and [`encode::visibility`] stay public for tests and
//!   benchmarks of each stage;
//! - the archive: [`archive::write`], [`archive::Decoder`] (push) with
//!   [`archive::Assembler`], [`archive::read_file`] / [`archive::read_bytes`],
//!   [`archive::validate`], [`archive::inspect_bytes`]; the layout's
//!   constants and records in [`archive::format`];
//! - fetching: [`client::loader`] ([`client::loader::open`],
//!   [`client::loader::spawn`]) and [`client::http`], by the URL scheme in
//!   [`routes`] (the server's patterns in [`routes::pattern`]);
//! - rendering: [`render::render`], [`render::GBuffer`], [`render::overview_camera`];
//!   the archive's poster drawn in [`render::poster`]; the GPU atlas without
//!   a device in [`render::atlas`]; [`render::gpu`]
//!   (feature `gpu`) with [`render::gpu::context`], [`render::gpu::renderer`],
//!   [`render::gpu::shaders`] and the progressive [`render::gpu::feed`];
//! - figures: [`eval::eval_model`], [`bench::report`], the accuracy bench
//!   [`bench::accuracy`] ([`bench::accuracy::run`]);
//! - serving: [`serve::run`], [`serve::router`], byte ranges in [`serve::ranges`];
//! - the simulator: [`simulate::simulate`] and its meshes in [`simulate::shapes`];
//! - shared leaves: [`raycast`] (the BVH), [`fsio`] (atomic output), [`png`].
//! ```no_run
//! let capture = lfm::capture::Capture::open("demo".as_ref())?;
//! println!("{} triangles, {} training views", capture.mesh.triangles.len(), capture.train.len());
//! # Ok::<(), lfm::capture::CaptureError>(())
//! ```

pub mod archive;
pub mod bench;
pub mod capture;
pub mod client;
pub mod encode;
pub mod eval;
pub mod fsio;
pub mod model;
pub mod png;
pub mod raycast;
pub mod render;
pub mod routes;
pub mod serve;
pub mod simulate;
