//! What can go wrong while simulating.

use crate::capture::CaptureError;
use crate::fsio::WriteError;
use std::path::PathBuf;

/// Result alias of this module.
pub type Result<T, E = SimulateError> = std::result::Result<T, E>;

/// What can go wrong while simulating.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimulateError {
    /// The scene file is malformed or inconsistent.
    #[error("{path}: {msg}")]
    Scene {
        /// The scene file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// The scene's mesh file could not be read.
    #[error(transparent)]
    Mesh(#[from] CaptureError),
    /// An output file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The output folder cannot be used.
    #[error("{path}: {msg}")]
    Output {
        /// The folder.
        path: PathBuf,
        /// Why.
        msg: String,
    },
}
