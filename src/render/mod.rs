//! Renderers of a decoded model: the CPU reference renderer of the paper's
//! Eq. 8 ([`cpu`], re-exported here), and the GPU renderer of the paper's §4
//! on wgpu ([`gpu`], behind the default `gpu` feature), which the native
//! viewer (`lfm view`) and the headless `lfm render` share line for line;
//! [`atlas`] is the GPU renderer's texture layout and packing, which needs no
//! device (the fuzzers run it); [`poster`] draws the archive's poster.

pub mod atlas;
mod cpu;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod poster;

pub use cpu::*;
