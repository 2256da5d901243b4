//! Captures: a triangle mesh plus photos taken by calibrated cameras.
//!
//! Four camera conventions are read: NeRF/Blender `transforms*.json`, COLMAP
//! text models, Agisoft Metashape's camera XML and RealityCapture's
//! registration CSV. Photos are decoded lazily, one at a time, to linear colour.
//!
//! `open` finds a capture's files, `split` divides views without a named split; `nerf`, `colmap`,
//! `metashape` and `realitycapture` read the camera files, `obj` and `ply` the meshes, `image` the photos;
//! `mesh` and `topology` hold the mesh and its edges, `mesh_file` reads one; `info` the summary
//! `lfm capture info` prints; `orient` the up direction and opening view; `error` what can be wrong.

mod camera;
pub mod colmap;
mod error;
mod image;
mod info;
mod mesh;
mod mesh_file;
pub mod metashape;
pub mod nerf;
mod obj;
mod open;
mod orient;
mod ply;
pub mod realitycapture;
mod split;
mod topology;

pub use crate::model::{linear_to_srgb, srgb_to_linear};
pub use camera::{Photo, distort, undistort};
pub use error::{CaptureError, Result};
pub use image::LinearImage;
pub use info::CaptureInfo;
pub use mesh::{Aabb, Mesh, area_weighted_normals};
pub use obj::write_obj;
pub use open::{CameraFormat, Capture};
pub use orient::{ONE_SIDED, OPENING_ELEVATION_DEG, Orientation, orientation};
pub use split::HOLDOUT_EVERY;
pub use topology::{EdgeTable, NO_EDGE};
