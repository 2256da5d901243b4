//! What can stop an encode.

use crate::capture::CaptureError;

/// Result alias of this module.
pub type Result<T, E = EncodeError> = std::result::Result<T, E>;

/// What can stop an encode.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// A photo or the mesh could not be read.
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// The options are inconsistent.
    #[error("invalid option: {0}")]
    Options(String),
    /// The capture cannot be encoded (e.g. no training camera).
    #[error("{0}")]
    Input(String),
    /// A part file of a sharded encode is missing, damaged or from another encode.
    #[error("{}: {msg}", path.display())]
    Part {
        /// The part file (or the folder of parts).
        path: std::path::PathBuf,
        /// What is wrong, and what to do.
        msg: String,
    },
}
