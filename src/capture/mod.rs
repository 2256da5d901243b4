//! Captures: a triangle mesh plus photos taken by calibrated cameras.
//!
//! Two camera conventions are read: NeRF/Blender `transforms*.json` and COLMAP
//! text models. Photos are decoded lazily, one at a time, to linear colour.

mod camera;
pub mod colmap;
mod image;
mod info;
mod mesh;
pub mod nerf;
mod obj;
mod ply;
mod topology;

pub use crate::model::{linear_to_srgb, srgb_to_linear};
pub use camera::Photo;
pub use image::LinearImage;
pub use info::CaptureInfo;
pub use mesh::{Aabb, Mesh, area_weighted_normals};
pub use obj::write_obj;
pub use topology::{EdgeTable, NO_EDGE};

use crate::model::Camera;

use std::path::{Path, PathBuf};

/// Result alias of this module.
pub type Result<T, E = CaptureError> = std::result::Result<T, E>;

/// Everything that can be wrong with a capture on disk. Each variant names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CaptureError {
    /// The file could not be opened or read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        #[source]
        source: std::io::Error,
    },
    /// A text or binary file does not follow its format; `line` is 0 when unknown.
    #[error("{}: {msg}", at(path, *line))]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number, 0 when the problem has no line.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// The mesh parsed but cannot be used (NaN vertex, bad index, no triangles).
    #[error("{path}: invalid mesh: {msg}")]
    InvalidMesh {
        /// The mesh file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// A camera uses a model this crate does not handle (e.g. lens distortion).
    #[error("{path}: unsupported camera: {msg}")]
    UnsupportedCamera {
        /// The camera file.
        path: PathBuf,
        /// Which model or parameter, and what to do about it.
        msg: String,
    },
    /// An image's size differs from what its camera declares.
    #[error(
        "{path}: image is {found_w}x{found_h} pixels but its camera declares {want_w}x{want_h}"
    )]
    ImageSize {
        /// The image file.
        path: PathBuf,
        /// Width found in the file.
        found_w: u32,
        /// Height found in the file.
        found_h: u32,
        /// Width the camera declares.
        want_w: u32,
        /// Height the camera declares.
        want_h: u32,
    },
    /// An image file exists but cannot be decoded.
    #[error("{path}: cannot decode image: {source}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's reason.
        #[source]
        source: ::image::ImageError,
    },
    /// A float (EXR) photo holds a NaN or infinite value: a renderer's or a
    /// converter's fault that would otherwise spread through the encoder's
    /// averages as NaN or vanish into zeros.
    #[error(
        "{path}: pixel ({x}, {y}) channel {channel} is {value}: photos must hold finite values (repair or re-render the image)"
    )]
    NonFinitePixel {
        /// The image file.
        path: PathBuf,
        /// Column.
        x: u32,
        /// Row (0 at the top).
        y: u32,
        /// 0 R, 1 G, 2 B, 3 alpha.
        channel: usize,
        /// The value found.
        value: f32,
    },
    /// A folder holds no capture this crate recognises.
    #[error(
        "{dir}: not a capture: expected transforms_train.json, transforms.json, or COLMAP cameras.txt + images.txt (in sparse/0/, sparse/ or the folder itself)"
    )]
    NotACapture {
        /// The folder.
        dir: PathBuf,
    },
    /// A capture folder has no mesh file.
    #[error("{dir}: no mesh found: expected mesh.obj, mesh.ply, or exactly one .obj/.ply file")]
    NoMesh {
        /// The folder.
        dir: PathBuf,
    },
}

fn at(path: &Path, line: usize) -> String {
    if line == 0 {
        path.display().to_string()
    } else {
        format!("{}:{line}", path.display())
    }
}

impl CaptureError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        CaptureError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
    pub(crate) fn parse(path: &Path, line: usize, msg: impl Into<String>) -> Self {
        CaptureError::Parse {
            path: path.to_path_buf(),
            line,
            msg: msg.into(),
        }
    }
}

/// Which camera convention a capture was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraFormat {
    /// NeRF/Blender `transforms*.json`.
    Nerf,
    /// COLMAP text model.
    Colmap,
}

/// A capture: the mesh, and the train and test cameras with their photos.
///
/// Images are not held in memory; [`Photo::load_image`] decodes one on demand.
#[derive(Debug, Clone)]
pub struct Capture {
    /// The capture's folder.
    pub root: PathBuf,
    /// The mesh file that was read.
    pub mesh_path: PathBuf,
    /// The mesh.
    pub mesh: Mesh,
    /// Cameras whose photos the encoder uses.
    pub train: Vec<Camera>,
    /// Held-back cameras, for measuring novel-view error.
    pub test: Vec<Camera>,
    /// Which camera convention the files use.
    pub format: CameraFormat,
}

/// Hold-out rule for captures without an explicit split (COLMAP, a single
/// `transforms.json`): every 8th image, sorted by name, is a test view. This is
/// the LLFF / mip-NeRF 360 convention, so figures compare with published ones.
pub const HOLDOUT_EVERY: usize = 8;

impl Capture {
    /// Opens a capture folder: finds the mesh and the camera files, checks that
    /// every photo exists and has the size its camera declares (headers only).
    pub fn open(dir: &Path) -> Result<Capture> {
        let mesh_path = find_mesh(dir)?;
        let mesh = Mesh::read(&mesh_path)?;
        let (train, test, format) = if let Some(cams) = nerf::read_dir(dir)? {
            (cams.0, cams.1, CameraFormat::Nerf)
        } else if let Some(cams) = colmap::read_dir(dir)? {
            (cams.0, cams.1, CameraFormat::Colmap)
        } else {
            return Err(CaptureError::NotACapture {
                dir: dir.to_path_buf(),
            });
        };
        for cam in train.iter().chain(&test) {
            cam.check_image_header()?;
        }
        Ok(Capture {
            root: dir.to_path_buf(),
            mesh_path,
            mesh,
            train,
            test,
            format,
        })
    }

    /// Train cameras followed by test cameras.
    pub fn cameras(&self) -> impl Iterator<Item = &Camera> {
        self.train.iter().chain(&self.test)
    }
}

/// Splits a name-sorted list by [`HOLDOUT_EVERY`]: (train, test).
pub(crate) fn holdout_split(cams: Vec<Camera>) -> (Vec<Camera>, Vec<Camera>) {
    let mut train = Vec::new();
    let mut test = Vec::new();
    for (i, c) in cams.into_iter().enumerate() {
        if i % HOLDOUT_EVERY == 0 {
            test.push(c);
        } else {
            train.push(c);
        }
    }
    (train, test)
}

fn find_mesh(dir: &Path) -> Result<PathBuf> {
    for name in ["mesh.obj", "mesh.ply"] {
        let p = dir.join(name);
        if p.is_file() {
            return Ok(p);
        }
    }
    let entries = std::fs::read_dir(dir).map_err(|e| CaptureError::io(dir, e))?;
    let mut found = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| CaptureError::io(dir, e))?.path();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        if matches!(ext.as_deref(), Some("obj" | "ply")) && path.is_file() {
            found.push(path);
        }
    }
    if found.len() == 1 {
        Ok(found.remove(0))
    } else {
        Err(CaptureError::NoMesh {
            dir: dir.to_path_buf(),
        })
    }
}
