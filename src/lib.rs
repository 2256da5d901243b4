//! lfm: edge-based non-uniform light field mapping.
//!
//! The crate is laid out one module per pipeline stage, and data only flows
//! forward: [`capture`] reads meshes, cameras and photos; [`simulate`] renders
//! a synthetic capture with exactly the effects a scene file names;
//! [`encode`] turns a capture into a [`model::Model`]; [`render`] is the CPU
//! reference renderer; [`eval`] measures error figures and reports.
//!
//! ```no_run
//! let capture = lfm::capture::Capture::open("demo".as_ref())?;
//! println!("{} triangles, {} training views", capture.mesh.triangles.len(), capture.train.len());
//! # Ok::<(), lfm::capture::CaptureError>(())
//! ```

pub mod archive;
pub mod bench;
pub mod capture;
pub mod encode;
pub mod eval;
pub mod fsio;
pub mod model;
pub mod png;
pub mod raycast;
pub mod render;
pub mod serve;
pub mod simulate;
