//! Why the GPU renderer cannot go on.

/// Why the GPU renderer cannot go on.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No usable adapter, or one lacking what the renderer needs.
    #[error("GPU not usable: {0}")]
    Unsupported(String),
    /// The model does not fit this device's limits.
    #[error("the model does not fit this GPU: {0}")]
    TooLarge(String),
    /// A device call failed.
    #[error("GPU error: {0}")]
    Device(String),
    /// An upload that does not match the model.
    #[error("GPU model: {0}")]
    Model(String),
}
