//! The GPU layout ([`crate::render::atlas`], which needs no device) against
//! a device: its limits and the map textures' format.

pub use crate::render::atlas::*;

/// The texture limits of a device's `limits`.
pub fn texture_limits(limits: &wgpu::Limits) -> TextureLimits {
    TextureLimits {
        max_side: limits.max_texture_dimension_2d,
        max_layers: limits.max_texture_array_layers,
    }
}

impl From<TooLarge> for super::GpuError {
    fn from(e: TooLarge) -> super::GpuError {
        super::GpuError::TooLarge(e.0)
    }
}
