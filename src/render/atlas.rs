//! Where the decoded model sits in the GPU renderer's textures, computed
//! from the geometry and the texture limits (not from the archive's atlas,
//! so a new archive layout is a new input here, never a new shader), the
//! packing of each term slot into those textures' bytes, and the
//! `#[repr(C)]` structs the shaders read. None of it needs a device, so the
//! fuzzers and the tests run it without one; [`super::gpu`] uploads what it
//! packs. Keep the structs in sync with `shaders/light_field.wgsl` and
//! `shaders/resolve.wgsl`.
//!
//! Surface maps: per size group one 2D texture array of RGBA texels
//! (Y, Cr, Cb of one term; alpha unused). Each triangle has three `s × s`
//! squares (one per slot, its texels in the lower-left half, texel (i, j) at
//! column i, row j), numbered `3·rank + slot` and laid row by row into pages
//! of at most 4096 texels a side. Layer `page · layers + slot` holds that
//! page's term slot `slot`, term `slot + 1`. View maps: one texture array for
//! all elements, element `e` in cell `e` of `view_res × view_res` cells laid
//! the same way.

use crate::model::{ElementMaps, Geometry, texel_index};
use bytemuck::{Pod, Zeroable};

/// The model does not fit the device's textures.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct TooLarge(pub String);

/// The texture limits a layout must respect (a device's, or WebGPU's
/// defaults where there is none).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextureLimits {
    /// Largest width and height of a 2D texture.
    pub max_side: u32,
    /// Most layers of a 2D texture array.
    pub max_layers: u32,
}

impl Default for TextureLimits {
    /// WebGPU's guaranteed minimums (8192 texels, 256 layers).
    fn default() -> TextureLimits {
        TextureLimits {
            max_side: 8192,
            max_layers: 256,
        }
    }
}

/// Row pitches of buffer-to-texture copies are multiples of this (WebGPU's
/// `COPY_BYTES_PER_ROW_ALIGNMENT`).
pub const ROW_ALIGN: u32 = 256;

/// Largest page side used, in texels, when the device allows it: large
/// enough that a model up to a million triangles at s = 4 fits a few pages,
/// small enough for every desktop GPU.
pub const PAGE_MAX: u32 = 4096;

/// "No element" in [`TriangleGpu::e`].
pub const NONE: u32 = u32::MAX;

/// One size group's place on the GPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GroupPlan {
    /// Texels per side.
    pub s: u32,
    /// First triangle of the group in draw order.
    pub start: u32,
    /// Triangles in the group.
    pub count: u32,
    /// Squares per page row.
    pub cols: u32,
    /// Square rows per page.
    pub rows: u32,
    /// Pages.
    pub pages: u32,
}

impl GroupPlan {
    /// Page width in texels.
    pub fn width(&self) -> u32 {
        self.cols * self.s
    }

    /// Page height in texels.
    pub fn height(&self) -> u32 {
        self.rows * self.s
    }

    /// (page, x, y) of square `q`.
    pub fn square(&self, q: u32) -> (u32, u32, u32) {
        let per_page = self.cols * self.rows;
        let (page, r) = (q / per_page, q % per_page);
        (page, (r % self.cols) * self.s, (r / self.cols) * self.s)
    }
}

/// Cells of `cell`-texel squares laid row by row into pages.
fn grid(items: u32, cell: u32, page_max: u32) -> (u32, u32, u32) {
    let side = (page_max / cell).max(1);
    let cols = side.min(items.max(1));
    let rows = side.min(items.div_ceil(cols).max(1));
    let pages = items.div_ceil(cols * rows).max(1);
    (cols, rows, pages)
}

/// The whole model's place on the GPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GpuLayout {
    /// One per size class.
    pub groups: Vec<GroupPlan>,
    /// Triangles in draw order (grouped by size class, increasing within).
    pub order: Vec<u32>,
    /// Term slots per page (layers = pages × this).
    pub layers: u32,
    /// View maps are `view_res²`.
    pub view_res: u32,
    /// View cells per page row.
    pub view_cols: u32,
    /// View cell rows per page.
    pub view_rows: u32,
    /// View pages.
    pub view_pages: u32,
}

/// Texture array layers allocated for `pages` pages of `layers` terms: at
/// least two, since a one-layer array binds as a plain 2D texture on GL.
pub fn array_layers(pages: u32, layers: u32) -> u32 {
    (pages * layers).max(2)
}

impl GpuLayout {
    /// The layout of `g` with room for `layers` terms, or why the device
    /// cannot hold it.
    pub fn new(g: &Geometry, layers: u32, limits: &TextureLimits) -> Result<GpuLayout, TooLarge> {
        let page_max = PAGE_MAX.min(limits.max_side);
        let max_layers = limits.max_layers;
        let layers = layers.max(1);
        let mut by_class: Vec<Vec<u32>> = vec![Vec::new(); g.size_classes.len()];
        for (t, &c) in g.triangle_class.iter().enumerate() {
            by_class[c as usize].push(t as u32);
        }
        let mut groups = Vec::with_capacity(by_class.len());
        let mut order = Vec::with_capacity(g.triangles.len());
        for (c, tris) in by_class.into_iter().enumerate() {
            let s = g.size_classes[c].max(1);
            if s > page_max {
                return Err(TooLarge(format!(
                    "size class {s} exceeds this GPU's {page_max}-texel textures"
                )));
            }
            let (cols, rows, pages) = grid(3 * tris.len() as u32, s, page_max);
            if pages * layers > max_layers {
                return Err(TooLarge(format!(
                    "size group {c} needs {pages} pages × {layers} terms = {} texture layers; this GPU allows {max_layers}",
                    pages * layers
                )));
            }
            groups.push(GroupPlan {
                s,
                start: order.len() as u32,
                count: tris.len() as u32,
                cols,
                rows,
                pages,
            });
            order.extend(tris);
        }
        let n = g.view_res.max(1);
        if n > page_max {
            return Err(TooLarge(format!(
                "view maps of {n}² exceed this GPU's {page_max}-texel textures"
            )));
        }
        let (view_cols, view_rows, view_pages) = grid(g.elements.len() as u32, n, page_max);
        if view_pages * layers > max_layers {
            return Err(TooLarge(format!(
                "view maps need {view_pages} pages × {layers} terms = {} texture layers; this GPU allows {max_layers}",
                view_pages * layers
            )));
        }
        Ok(GpuLayout {
            groups,
            order,
            layers,
            view_res: n,
            view_cols,
            view_rows,
            view_pages,
        })
    }

    /// (page, x, y) of element `e`'s view cell.
    pub fn view_cell(&self, e: u32) -> (u32, u32, u32) {
        let per_page = self.view_cols * self.view_rows;
        let (page, r) = (e / per_page, e % per_page);
        (
            page,
            (r % self.view_cols) * self.view_res,
            (r / self.view_cols) * self.view_res,
        )
    }

    /// View page width and height in texels.
    pub fn view_size(&self) -> (u32, u32) {
        (
            self.view_cols * self.view_res,
            self.view_rows * self.view_res,
        )
    }

    /// Bytes of the textures this layout allocates at RGBA32F (16 per texel).
    pub fn texture_bytes(&self) -> u64 {
        let (vw, vh) = self.view_size();
        let mut b = vw as u64 * vh as u64 * array_layers(self.view_pages, self.layers) as u64;
        for g in &self.groups {
            b += g.width() as u64 * g.height() as u64 * array_layers(g.pages, self.layers) as u64;
        }
        16 * b
    }

    /// The per-element records.
    pub fn elements(&self, g: &Geometry) -> Vec<ElementGpu> {
        g.elements
            .iter()
            .enumerate()
            .map(|(i, el)| {
                let (page, x, y) = self.view_cell(i as u32);
                ElementGpu {
                    x: el.frame[0].extend(0.0).to_array(),
                    y: el.frame[1].extend(0.0).to_array(),
                    cell: [x, y, page, 0],
                }
            })
            .collect()
    }

    /// The per-triangle records, in draw order.
    pub fn triangles(&self, g: &Geometry) -> Vec<TriangleGpu> {
        let mut out = Vec::with_capacity(self.order.len());
        for grp in &self.groups {
            for rank in 0..grp.count {
                let t = self.order[(grp.start + rank) as usize] as usize;
                let te = g.triangle_elements[t];
                let mut e = [NONE; 3];
                let (mut origin, mut page) = ([0u32; 3], [0u32; 3]);
                for k in 0..3 {
                    // A slot repeating an earlier slot's element (degenerate
                    // triangles) adds nothing, as in the CPU renderer.
                    if te[k] != NONE && !(0..k).any(|j| te[j] == te[k]) {
                        e[k] = te[k];
                    }
                    let (p, x, y) = grp.square(3 * rank + k as u32);
                    origin[k] = x | (y << 16);
                    page[k] = p;
                }
                out.push(TriangleGpu {
                    v: g.triangles[t],
                    e,
                    origin,
                    page,
                    _pad: [0; 4],
                });
            }
        }
        out
    }
}

/// The per-frame uniform (`Frame` in the shaders).
#[repr(C, align(16))]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct FrameUniform {
    /// World to clip space, column-major.
    pub clip_from_world: [[f32; 4]; 4],
    /// Eye position (w unused).
    pub eye: [f32; 4],
    /// Background colour, linear RGBA, for display targets.
    pub background: [f32; 4],
    /// Term slots per page.
    pub layers: u32,
    /// View map side.
    pub view_res: u32,
    /// 1 / the view atlas's width and height.
    pub view_texel: [f32; 2],
    /// 0: YCrCb, 1: RGB.
    pub colour: u32,
    /// 0: float target (alpha = coverage), 1: display.
    pub mode: u32,
    /// Terms drawn.
    pub terms: u32,
    /// Terms one draw adds (1: one pass per term).
    pub batch: u32,
}

/// One size group's uniform (`Group` in the shader).
#[repr(C, align(16))]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GroupUniform {
    /// Texels per side.
    pub s: u32,
    /// Padding.
    pub _pad: u32,
    /// 1 / the atlas's width and height.
    pub texel: [f32; 2],
}

/// One triangle (`Triangle` in the shader). Where its squares and its
/// elements' view cells sit is computed here once, so the fragment shader
/// does no integer division (which software rasterisers run lane by lane).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct TriangleGpu {
    /// Vertex indices.
    pub v: [u32; 3],
    /// Element per slot, or [`NONE`].
    pub e: [u32; 3],
    /// Per slot, its square's top-left texel: x | y << 16.
    pub origin: [u32; 3],
    /// Per slot, its square's page.
    pub page: [u32; 3],
    /// Padding.
    pub _pad: [u32; 4],
}

/// One element (`Element` in the shader): its frame's x and y axes and
/// where its view maps sit.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ElementGpu {
    /// Frame x (w unused).
    pub x: [f32; 4],
    /// Frame y (w unused).
    pub y: [f32; 4],
    /// View cell: top-left x, y, page, unused.
    pub cell: [u32; 4],
}

const _: () = assert!(std::mem::size_of::<FrameUniform>() == 128);
const _: () = assert!(std::mem::size_of::<GroupUniform>() == 16);
const _: () = assert!(std::mem::size_of::<TriangleGpu>() == 64);
const _: () = assert!(std::mem::size_of::<ElementGpu>() == 48);

/// Where one page's layer lies in a staging buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PageCopy {
    /// `None`: the view maps; `Some(g)`: size group `g`'s surface maps.
    pub group: Option<usize>,
    /// Array layer.
    pub layer: u32,
    /// Offset in the buffer.
    pub offset: u64,
    /// Row pitch (a multiple of 256).
    pub bytes_per_row: u32,
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
}

fn pitch(width: u32, texel: u32) -> u32 {
    (width * texel).next_multiple_of(ROW_ALIGN)
}

/// The copies term slot `slot` needs and the buffer size they take.
pub fn plan(layout: &GpuLayout, slot: u32, texel: u32) -> (Vec<PageCopy>, u64) {
    let mut copies = Vec::new();
    let mut offset = 0u64;
    let (vw, vh) = layout.view_size();
    for page in 0..layout.view_pages {
        copies.push(PageCopy {
            group: None,
            layer: page * layout.layers + slot,
            offset,
            bytes_per_row: pitch(vw, texel),
            width: vw,
            height: vh,
        });
        offset += pitch(vw, texel) as u64 * vh as u64;
    }
    for (gi, g) in layout.groups.iter().enumerate() {
        if g.count == 0 {
            continue;
        }
        for page in 0..g.pages {
            copies.push(PageCopy {
                group: Some(gi),
                layer: page * layout.layers + slot,
                offset,
                bytes_per_row: pitch(g.width(), texel),
                width: g.width(),
                height: g.height(),
            });
            offset += pitch(g.width(), texel) as u64 * g.height() as u64;
        }
    }
    (copies, offset)
}

/// Texel (i, j) of an `s`-texel triangle stepped back onto its half of the
/// square (i + j ≤ s − 1), the larger index first: the spec's rule, as
/// `model::texel_taps` applies it.
pub fn step_back(s: u32, i: u32, j: u32) -> (u32, u32) {
    let (mut i, mut j) = (i.min(s - 1), j.min(s - 1));
    while i + j > s - 1 {
        if i >= j { i -= 1 } else { j -= 1 }
    }
    (i, j)
}

/// Writes term slot `slot` of `model` (each element's `slot`-th term per
/// channel, zero where a channel has fewer) into `out`, laid as `copies`.
pub fn pack(
    layout: &GpuLayout,
    g: &Geometry,
    maps: &[ElementMaps],
    slot: usize,
    copies: &[PageCopy],
    texel: u32,
    out: &mut [u8],
) {
    let put = |out: &mut [u8], copy: &PageCopy, x: u32, y: u32, v: [f32; 3]| {
        let at =
            (copy.offset + y as u64 * copy.bytes_per_row as u64 + x as u64 * texel as u64) as usize;
        for (c, value) in v.iter().enumerate() {
            if texel == 16 {
                out[at + 4 * c..at + 4 * c + 4].copy_from_slice(&value.to_le_bytes());
            } else {
                let h = half::f16::from_f32(*value).to_le_bytes();
                out[at + 2 * c..at + 2 * c + 2].copy_from_slice(&h);
            }
        }
    };
    let first_page = |group: Option<usize>| {
        copies
            .iter()
            .position(|c| c.group == group)
            .expect("the plan has every page")
    };
    let n = layout.view_res;
    let view0 = first_page(None);
    for (e, maps) in maps.iter().enumerate() {
        let (page, ox, oy) = layout.view_cell(e as u32);
        let copy = &copies[view0 + page as usize];
        let terms = maps.channels.each_ref().map(|c| c.get(slot));
        if terms.iter().all(Option::is_none) {
            continue;
        }
        for j in 0..n {
            for i in 0..n {
                let k = (j * n + i) as usize;
                let v = terms.map(|t| t.and_then(|t| t.view.get(k).copied()).unwrap_or(0.0));
                put(out, copy, ox + i, oy + j, v);
            }
        }
    }
    for (gi, grp) in layout.groups.iter().enumerate() {
        if grp.count == 0 {
            continue;
        }
        let page0 = first_page(Some(gi));
        let s = grp.s;
        for rank in 0..grp.count {
            let t = layout.order[(grp.start + rank) as usize] as usize;
            for k in 0..3 {
                let e = g.triangle_elements[t][k];
                if e == NONE {
                    continue;
                }
                let el = &g.elements[e as usize];
                let Some(&off) = el.texel_offsets.get(g.triangle_slots[t][k] as usize) else {
                    continue;
                };
                let Some(m) = maps.get(e as usize) else {
                    continue;
                };
                let terms = m.channels.each_ref().map(|c| c.get(slot));
                if terms.iter().all(Option::is_none) {
                    continue;
                }
                let (page, ox, oy) = grp.square(3 * rank + k as u32);
                let copy = &copies[page0 + page as usize];
                // The whole square: a texel past the hypotenuse holds the one
                // the spec's step-back reads there, so bilinear sampling
                // reproduces the spec's taps.
                for j in 0..s {
                    for i in 0..s {
                        let (si, sj) = step_back(s, i, j);
                        let at = off as usize + texel_index(s, si, sj) as usize;
                        let v = terms
                            .map(|t| t.and_then(|t| t.surface.get(at).copied()).unwrap_or(0.0));
                        put(out, copy, ox + i, oy + j, v);
                    }
                }
            }
        }
    }
}

/// Term slot `slot` of a model packed as [`plan`] lays it, with `texel`
/// bytes per texel (16: RGBA32F, 8: RGBA16F): the copies and their bytes.
pub fn pack_slot(
    layout: &GpuLayout,
    g: &Geometry,
    maps: &[ElementMaps],
    slot: usize,
    texel: u32,
) -> (Vec<PageCopy>, Vec<u8>) {
    let (copies, size) = plan(layout, slot as u32, texel);
    let mut bytes = vec![0u8; size as usize];
    pack(layout, g, maps, slot, &copies, texel, &mut bytes);
    (copies, bytes)
}
