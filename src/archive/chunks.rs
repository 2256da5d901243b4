//! The decoded chunks and the places the geometry records: what the chunk
//! parsers make, the decoder yields and the layout rules check, in a leaf
//! file of its own so that none of those imports another for them.

use crate::model::Geometry;

/// A decoded term chunk: one term of one size group, dequantised.
#[derive(Debug, Clone, PartialEq)]
pub struct TermChunk {
    /// Term, 1-based.
    pub term: u16,
    /// Size group.
    pub group: u16,
    /// Texels per side.
    pub s: u32,
    /// The group's triangles' patches: per triangle (in group order), per
    /// slot, per channel, the texel values (s(s+1)/2 each).
    pub patches: Vec<[[Vec<f32>; 3]; 3]>,
    /// The group's view-attached elements: presence mask and, per channel, the view map.
    pub views: Vec<(u8, [Vec<f32>; 3])>,
}

/// Where a triangle's block sits in its group's atlas (spec: *Atlas*).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AtlasPlace {
    /// Page.
    pub page: u32,
    /// Left column of the block, texels.
    pub x: u32,
    /// Top row of the block, texels.
    pub y: u32,
    /// The triangle's position in its group.
    pub rank: u32,
}

/// Where an element's view maps are stored (spec: *View groups*).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViewPlace {
    /// The size group whose term chunks hold them.
    pub group: u32,
    /// The element's position among that group's elements.
    pub rank: u32,
}

/// A decoded geometry chunk.
#[derive(Debug, Clone, PartialEq)]
pub struct GeometryChunk {
    /// The geometry (its colour space is the default until the manifest names it).
    pub geometry: Geometry,
    /// Per triangle, its atlas place.
    pub places: Vec<AtlasPlace>,
    /// Per element, its view place.
    pub views: Vec<ViewPlace>,
}
