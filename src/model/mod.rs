//! The light field model every stage after encoding shares: cameras,
//! geometry (mesh, partition elements with their local frames, texel grids
//! per size class) and, per element, K surface maps and K view maps per
//! colour channel, with the lattice and colour maths the renderers use.
//!
//! Channels are linear YCrCb (BT.601 weights on linear RGB: 0 is Y, 1 Cr,
//! 2 Cb; chroma usually carries half the terms of luma) or, for NMF, linear
//! R, G, B ([`ColourSpace`]).

mod camera;

pub use camera::Camera;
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

/// Texels of a triangle with `s` texels per side: texel `(i, j)` for
/// `i + j ≤ s − 1`, centred at barycentrics `b1 = (i + ½)/s`, `b2 = (j + ½)/s`,
/// the lower-left half of an `s × s` square (so a GPU atlas can filter it
/// bilinearly). No centre sits on a vertex; the diagonal ones sit on side (1, 2).
pub fn texel_count(s: u32) -> u32 {
    s * (s + 1) / 2
}

/// Index of texel `(i, j)`: rows of constant `j`, each `s − j` long.
pub fn texel_index(s: u32, i: u32, j: u32) -> u32 {
    // Σ_{j' < j} (s − j') = j·s − j(j − 1)/2
    j * s - j * j.saturating_sub(1) / 2 + i
}

/// Barycentrics (b0, b1, b2) of every texel centre of a size class, in index order.
pub fn texel_barycentrics(s: u32) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(texel_count(s) as usize);
    for j in 0..s {
        for i in 0..s - j {
            let b1 = (i as f32 + 0.5) / s as f32;
            let b2 = (j as f32 + 0.5) / s as f32;
            out.push([(1.0 - b1 - b2).max(0.0), b1, b2]);
        }
    }
    out
}

/// Bilinear taps (texel index, weight) for barycentrics (b1, b2), clamped to
/// the texels that exist.
pub fn texel_taps(s: u32, b1: f32, b2: f32) -> [(u32, f32); 4] {
    let x = (b1 * s as f32 - 0.5).clamp(0.0, (s - 1) as f32);
    let y = (b2 * s as f32 - 0.5).clamp(0.0, (s - 1) as f32);
    let (i0, j0) = (x.floor() as u32, y.floor() as u32);
    let (fx, fy) = (x - i0 as f32, y - j0 as f32);
    let tap = |i: u32, j: u32| {
        let (mut i, mut j) = (i.min(s - 1), j.min(s - 1));
        // Outside the triangle's half of the square: step back onto it.
        while i + j > s - 1 {
            if i >= j { i -= 1 } else { j -= 1 }
        }
        texel_index(s, i, j)
    };
    [
        (tap(i0, j0), (1.0 - fx) * (1.0 - fy)),
        (tap(i0 + 1, j0), fx * (1.0 - fy)),
        (tap(i0, j0 + 1), (1.0 - fx) * fy),
        (tap(i0 + 1, j0 + 1), fx * fy),
    ]
}

/// The cells of an `n × n` view map whose centre lies inside the unit disc
/// (x, y) = ((u + ½)/n, (v + ½)/n) with (2x − 1)² + (2y − 1)² ≤ 1, in
/// row-major order: the cells archives of version 2 store. A unit eye
/// direction always maps inside the disc (Eq. 4), so the corners beyond it
/// are reached only by a bilinear tap next to the horizon.
pub fn disc_cells(n: u32) -> Vec<u32> {
    let inside = |u: u32, v: u32| {
        // Integer test: (2u + 1 − n)² + (2v + 1 − n)² ≤ n².
        let (a, b) = (2 * u as i64 + 1 - n as i64, 2 * v as i64 + 1 - n as i64);
        a * a + b * b <= (n as i64) * (n as i64)
    };
    (0..n * n).filter(|&c| inside(c % n, c / n)).collect()
}

/// For every cell of an `n × n` view map, the position in [`disc_cells`] of
/// the stored cell whose value it takes: itself inside the disc, else the
/// nearest disc cell of its own row (every row has one: its middle cells).
/// Row-wise, so that a reader fills a map in one pass at any resolution.
pub fn disc_sources(n: u32) -> Vec<u32> {
    let mut out = Vec::with_capacity((n * n) as usize);
    let mut base = 0u32;
    for v in 0..n {
        let b = 2 * v as i64 + 1 - n as i64;
        let row: Vec<u32> = (0..n)
            .filter(|&u| {
                let a = 2 * u as i64 + 1 - n as i64;
                a * a + b * b <= (n as i64) * (n as i64)
            })
            .collect();
        let (lo, hi) = (row[0], row[row.len() - 1]);
        for u in 0..n {
            out.push(base + u.clamp(lo, hi) - lo);
        }
        base += row.len() as u32;
    }
    out
}

/// A full `n × n` view map from its disc cells' values (see [`disc_sources`]).
pub fn expand_disc(sources: &[u32], stored: &[f32]) -> Vec<f32> {
    sources
        .iter()
        .map(|&k| stored.get(k as usize).copied().unwrap_or(0.0))
        .collect()
}

/// Bilinear taps (cell index, weight) into an `n × n` view map at
/// view-map coordinates (x, y) ∈ [0, 1]², clamped at the border.
pub fn view_taps(n: u32, x: f32, y: f32) -> [(u32, f32); 4] {
    let fx = (x * n as f32 - 0.5).clamp(0.0, (n - 1) as f32);
    let fy = (y * n as f32 - 0.5).clamp(0.0, (n - 1) as f32);
    let (i0, j0) = (fx.floor() as u32, fy.floor() as u32);
    let (i1, j1) = ((i0 + 1).min(n - 1), (j0 + 1).min(n - 1));
    let (ax, ay) = (fx - i0 as f32, fy - j0 as f32);
    [
        (j0 * n + i0, (1.0 - ax) * (1.0 - ay)),
        (j0 * n + i1, ax * (1.0 - ay)),
        (j1 * n + i0, (1.0 - ax) * ay),
        (j1 * n + i1, ax * ay),
    ]
}

/// View-map coordinates of a unit direction `d` in a frame (paper Eq. 4).
pub fn view_coords(frame: &[Vec3; 3], d: Vec3) -> (f32, f32) {
    ((d.dot(frame[0]) + 1.0) * 0.5, (d.dot(frame[1]) + 1.0) * 0.5)
}

/// Linear RGB to YCrCb (BT.601 weights).
#[inline]
pub fn rgb_to_ycrcb(c: [f32; 3]) -> [f32; 3] {
    let y = 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
    [y, (c[0] - y) * (0.5 / 0.701), (c[2] - y) * (0.5 / 0.886)]
}

/// Inverse of [`rgb_to_ycrcb`].
pub fn ycrcb_to_rgb(c: [f32; 3]) -> [f32; 3] {
    let r = c[0] + c[1] * (0.701 / 0.5);
    let b = c[0] + c[2] * (0.886 / 0.5);
    let g = (c[0] - 0.299 * r - 0.114 * b) / 0.587;
    [r, g, b]
}

/// sRGB transfer function, encoded value in [0, 1] to linear.
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Inverse of [`srgb_to_linear`]; clamps to [0, 1] first.
pub fn linear_to_srgb(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        v * 12.92
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texel_indices_are_dense_and_ordered() {
        for s in [1, 2, 3, 4, 8, 16] {
            let mut k = 0;
            for j in 0..s {
                for i in 0..s - j {
                    assert_eq!(texel_index(s, i, j), k, "s={s} i={i} j={j}");
                    k += 1;
                }
            }
            assert_eq!(k, texel_count(s));
            assert_eq!(texel_barycentrics(s).len() as u32, k);
        }
    }

    #[test]
    fn texel_taps_reproduce_texel_centres() {
        let s = 8;
        for (k, b) in texel_barycentrics(s).iter().enumerate() {
            let taps = texel_taps(s, b[1], b[2]);
            let w: f32 = taps.iter().filter(|t| t.0 == k as u32).map(|t| t.1).sum();
            assert!((w - 1.0).abs() < 1e-5, "texel {k}: {taps:?}");
        }
    }

    #[test]
    fn colour_transform_round_trips() {
        for c in [
            [0.2, 0.5, 0.9],
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [3.0, 2.0, 1.0],
        ] {
            let back = ycrcb_to_rgb(rgb_to_ycrcb(c));
            for k in 0..3 {
                assert!((back[k] - c[k]).abs() < 1e-5, "{c:?} -> {back:?}");
            }
        }
        assert!((rgb_to_ycrcb([1.0, 1.0, 1.0])[0] - 1.0).abs() < 1e-6);
    }
}
