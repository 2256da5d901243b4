//! The capture simulator: ray-traces a scene from a rig of cameras and writes
//! a capture in the NeRF layout, computing exactly the effects the scene lists.
//!
//! `scene` parses scene files, `shapes` builds their meshes, `rig` places
//! the cameras, `render` shades a view, `flaws` adds what real captures suffer
//! (calibration error, exposure, noise, an approximate mesh; `decimate`
//! coarsens the mesh), `run` writes the capture, `degrade` applies the
//! flaws to a capture that exists; `error` what can go wrong.

mod decimate;
mod degrade;
mod error;
mod flaws;
mod render;
mod rig;
mod run;
mod scene;
pub mod shapes;

pub use crate::model::reprojection_rms;
pub use decimate::decimate;
pub use degrade::{Flaws, degrade_capture};
pub use error::{Result, SimulateError};
pub use flaws::Development;
pub use render::{RenderStats, Renderer};
pub use rig::{fibonacci_sphere, rig_cameras};
pub use run::{FlawReport, Options, Report, build_mesh, simulate};
pub use scene::{
    DEMO_SCENE, Effect, Exposure, Glossy, GlossyModel, Light, Material, MeshError, MeshSpec,
    Pattern, PatternKind, PoseError, Rig, Scene, SensorNoise,
};
