//! The light field model every stage after encoding shares: cameras,
//! geometry (mesh, partition elements with their local frames, texel grids
//! per size class) and, per element, K surface maps and K view maps per
//! colour channel, with the lattice and colour maths the renderers use.
//!
//! Channels are linear YCrCb (BT.601 weights on linear RGB: 0 is Y, 1 Cr,
//! 2 Cb; chroma usually carries half the terms of luma) or, for NMF, linear
//! R, G, B ([`ColourSpace`]).
//!
//! `light_field` holds the model's types; `lattice` the texel grid of a
//! triangle; `disc` the view map's cells and taps; `colour` the colour
//! transforms; `camera` the pinhole camera.

mod camera;
mod colour;
mod disc;
mod lattice;
mod light_field;
mod source;

pub use camera::{Camera, Distortion, reprojection_rms};
pub use colour::{linear_to_srgb, rgb_to_ycrcb, srgb_to_linear, ycrcb_to_rgb};
pub use disc::{disc_cells, disc_sources, expand_disc, view_coords, view_taps};
pub use lattice::{
    PAGE_MAX, atlas_grid, term_chunk_len, texel_barycentrics, texel_count, texel_index, texel_taps,
};
pub use light_field::{
    ColourSpace, Element, ElementMaps, Geometry, LightField, Model, Partition, Term, Truncated,
};
pub use source::{CHUNK_ZSTD_LEVEL, MapSource, ModelSource, TermMaps, TermRef};
