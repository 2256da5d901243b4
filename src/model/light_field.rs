//! The model's types: geometry and partition elements, maps per term, and a
//! model truncated to K terms as the renderers evaluate it.

use super::{disc_cells, view_taps, ycrcb_to_rgb};
use glam::Vec3;

/// How the surface light field is split into independently factored parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Partition {
    /// Wang et al.: one element per mesh edge (its bi-triangle), weights b_i·b_j / Σ.
    #[default]
    Edge,
    /// Chen et al.: one element per vertex (its ring), hat weights b_v.
    Vertex,
}

/// The colour space of the maps' three channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColourSpace {
    /// Linear Y, Cr, Cb (BT.601 weights): chroma can carry fewer terms.
    #[default]
    YCrCb,
    /// Linear R, G, B: for non-negative factorisations (NMF), whose factors
    /// must stay non-negative and so cannot mix channels.
    Rgb,
}

/// One partition element: an edge's bi-triangle (or a vertex's ring).
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// The triangles it covers, in increasing order.
    pub triangles: Vec<u32>,
    /// Offset of each triangle's texels in the element's surface maps.
    pub texel_offsets: Vec<u32>,
    /// Rows of the element's matrix (texels over all its triangles).
    pub rows: u32,
    /// Local frame: x, y, z (z = surface normal at the edge's midpoint).
    pub frame: [Vec3; 3],
    /// Where view directions are measured from: the edge's midpoint (the vertex).
    pub centre: Vec3,
}

/// Geometry shared by the encoder, the archive and the renderers.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals.
    pub normals: Vec<Vec3>,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Which partition made the elements.
    pub partition: Partition,
    /// The elements.
    pub elements: Vec<Element>,
    /// Per triangle and slot, the element: slot k is side (k, k+1) for the
    /// edge partition and corner k for the vertex partition.
    pub triangle_elements: Vec<[u32; 3]>,
    /// Per triangle and slot, the triangle's position in that element's list.
    pub triangle_slots: Vec<[u32; 3]>,
    /// Texels along a triangle side, per size class, increasing.
    pub size_classes: Vec<u32>,
    /// Each triangle's size class (index into `size_classes`).
    pub triangle_class: Vec<u8>,
    /// View maps are `view_res × view_res`.
    pub view_res: u32,
    /// What the maps' channels are.
    pub colour: ColourSpace,
}

impl Geometry {
    /// Texels along a side of triangle `t`.
    pub fn texels_per_side(&self, t: usize) -> u32 {
        self.size_classes[self.triangle_class[t] as usize]
    }

    /// The resampled light field at 8-bit RGB: Σ over elements of rows ×
    /// view cells × 3, the reference for compression ratios.
    pub fn raw_resampled_bytes(&self) -> u64 {
        let n2 = (self.view_res * self.view_res) as u64;
        self.elements.iter().map(|e| e.rows as u64 * n2 * 3).sum()
    }
}

/// One approximation term: a surface map (one value per element texel) and a
/// view map (`view_res²` values, row-major, y major).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Term {
    /// Surface map.
    pub surface: Vec<f32>,
    /// View map.
    pub view: Vec<f32>,
}

/// An element's terms per channel (Y, Cr, Cb).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ElementMaps {
    /// Terms per channel, most significant first.
    pub channels: [Vec<Term>; 3],
}

/// A factored light field.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Geometry.
    pub geometry: Geometry,
    /// Maps per element, indexed like `geometry.elements`.
    pub maps: Vec<ElementMaps>,
    /// The coarse level: a view-independent linear RGB colour per vertex,
    /// shown before term 1 arrives (empty: none).
    pub coarse: Vec<[f32; 3]>,
}

impl Model {
    /// Bytes of the maps as 32-bit floats, and as 8-bit values plus a
    /// per-map scale and bias (two f32), when each element keeps
    /// `terms(e)` = [Y, Cr, Cb] terms.
    pub fn map_bytes(&self, terms: impl Fn(usize) -> [usize; 3]) -> (u64, u64) {
        // View maps as archives store them: their disc cells; one repeated
        // bit for bit from an earlier element's map of the same term and
        // channel (a shared codeword) costs a 2-byte index, not its values.
        let d = disc_cells(self.geometry.view_res).len() as u64;
        let mut seen: std::collections::HashSet<(usize, usize, Vec<u32>)> = Default::default();
        let (mut f, mut q) = (0u64, 0u64);
        for (e, el) in self.geometry.elements.iter().enumerate() {
            let want = terms(e);
            for (c, &k) in want.iter().enumerate() {
                for t in 0..k {
                    let rows = el.rows as u64;
                    let fresh = match self.maps.get(e).and_then(|m| m.channels[c].get(t)) {
                        Some(term) => {
                            seen.insert((c, t, term.view.iter().map(|v| v.to_bits()).collect()))
                        }
                        None => true,
                    };
                    let view = if fresh { d } else { 0 };
                    f += 4 * (rows + view) + if fresh { 0 } else { 2 };
                    q += rows + view + if fresh { 16 } else { 8 + 2 };
                }
            }
        }
        (f, q)
    }

    /// Terms each element has per channel: what [`Truncated`] needs to
    /// render the whole model.
    pub fn term_counts(&self) -> Vec<[usize; 3]> {
        self.maps
            .iter()
            .map(|m| [0, 1, 2].map(|c| m.channels[c].len()))
            .collect()
    }

    /// Scans every map value; the first non-finite one, as (element, channel, term).
    pub fn first_non_finite(&self) -> Option<(usize, usize, usize)> {
        for (e, m) in self.maps.iter().enumerate() {
            for (c, terms) in m.channels.iter().enumerate() {
                for (k, t) in terms.iter().enumerate() {
                    if t.surface.iter().chain(&t.view).any(|v| !v.is_finite()) {
                        return Some((e, c, k));
                    }
                }
            }
        }
        None
    }
}

/// A light field that the renderers can evaluate: the factored model, or
/// the encoder's unfactored resampled field.
pub trait LightField: Sync {
    /// Linear RGB of element `e`'s part of the light field on triangle `t`
    /// (its `slot`-th triangle) at bilinear texel taps (indices within the
    /// triangle) and view-map coordinates.
    fn eval(
        &self,
        e: usize,
        slot: usize,
        t: usize,
        taps: &[(u32, f32); 4],
        view: (f32, f32),
    ) -> [f32; 3];
}

/// A model evaluated with a chosen number of terms per element and channel.
pub struct Truncated<'a> {
    /// The model.
    pub model: &'a Model,
    /// Terms kept per element: [Y, Cr, Cb], each at most what the model has.
    pub terms: &'a [[usize; 3]],
}

impl LightField for Truncated<'_> {
    fn eval(
        &self,
        e: usize,
        slot: usize,
        _t: usize,
        taps: &[(u32, f32); 4],
        view: (f32, f32),
    ) -> [f32; 3] {
        let g = &self.model.geometry;
        let off = g.elements[e].texel_offsets[slot] as usize;
        let vt = view_taps(g.view_res, view.0, view.1);
        let mut ycc = [0f32; 3];
        for (c, terms) in self.model.maps[e].channels.iter().enumerate() {
            let keep = self.terms[e][c].min(terms.len());
            for term in &terms[..keep] {
                let s: f32 = taps
                    .iter()
                    .map(|&(i, w)| w * term.surface[off + i as usize])
                    .sum();
                let v: f32 = vt.iter().map(|&(i, w)| w * term.view[i as usize]).sum();
                ycc[c] += s * v;
            }
        }
        match g.colour {
            ColourSpace::YCrCb => ycrcb_to_rgb(ycc),
            ColourSpace::Rgb => ycc,
        }
    }
}
