//! The capture simulator: ray-traces a scene from a rig of cameras and writes
//! a capture in the NeRF layout, computing exactly the effects the scene lists.
//!
//! `scene` parses scene files, `shapes` builds their meshes, `rig` places
//! the cameras, `render` shades a view, `run` writes the capture; `error`
//! what can go wrong.

mod error;
mod render;
mod rig;
mod run;
mod scene;
pub mod shapes;

pub use error::{Result, SimulateError};
pub use render::{RenderStats, Renderer};
pub use rig::{fibonacci_sphere, rig_cameras};
pub use run::{Options, Report, build_mesh, simulate};
pub use scene::{
    DEMO_SCENE, Effect, Glossy, GlossyModel, Light, Material, MeshSpec, Pattern, PatternKind, Rig,
    Scene,
};
