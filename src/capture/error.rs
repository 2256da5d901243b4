//! Everything that can be wrong with a capture on disk.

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
        "{dir}: not a capture: expected transforms_train.json, transforms.json, COLMAP cameras.txt + images.txt (in sparse/0/, sparse/ or the folder itself), Metashape cameras.xml, or a RealityCapture registration .csv"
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
