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

/// Format of the map textures: RGBA16F on every device. Its 11-bit
/// mantissa (1e-3 relative) is finer than the archive's 8-bit maps, and
/// every device filters it; RGBA32F, where a device filters that too, only
/// doubled the memory (the teapot's 106.7 MB in `lfm view`).
pub fn map_format(_device: &wgpu::Device) -> wgpu::TextureFormat {
    wgpu::TextureFormat::Rgba16Float
}

/// Bytes per texel of a map format (RGBA32F or RGBA16F).
pub fn texel_bytes(f: wgpu::TextureFormat) -> u32 {
    if f == wgpu::TextureFormat::Rgba32Float {
        16
    } else {
        8
    }
}
