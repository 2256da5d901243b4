//! Where the decoded model sits on the GPU, computed from the geometry and
//! the device's limits (not from the archive's atlas, so a new archive
//! layout is a new input to [`super::upload`], never a new shader), and the
//! `#[repr(C)]` structs the shaders read. Keep the structs in sync with
//! `shaders/light_field.wgsl` and `shaders/resolve.wgsl`.
//!
//! Surface maps: per size group one 2D texture array of RGBA32F texels
//! (Y, Cr, Cb of one term; alpha unused). Each triangle has three `s × s`
//! squares (one per slot, its texels in the lower-left half, texel (i, j) at
//! column i, row j), numbered `3·rank + slot` and laid row by row into pages
//! of at most 4096 texels a side. Layer `page · layers + term` holds that
//! page's term. View maps: one texture array for all elements, element `e`
//! in cell `e` of `view_res × view_res` cells laid the same way.

use super::GpuError;
use crate::model::Geometry;
use bytemuck::{Pod, Zeroable};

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
    pub fn new(g: &Geometry, layers: u32, limits: &wgpu::Limits) -> Result<GpuLayout, GpuError> {
        let page_max = PAGE_MAX.min(limits.max_texture_dimension_2d);
        let max_layers = limits.max_texture_array_layers;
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
                return Err(GpuError::TooLarge(format!(
                    "size class {s} exceeds this GPU's {page_max}-texel textures"
                )));
            }
            let (cols, rows, pages) = grid(3 * tris.len() as u32, s, page_max);
            if pages * layers > max_layers {
                return Err(GpuError::TooLarge(format!(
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
            return Err(GpuError::TooLarge(format!(
                "view maps of {n}² exceed this GPU's {page_max}-texel textures"
            )));
        }
        let (view_cols, view_rows, view_pages) = grid(g.elements.len() as u32, n, page_max);
        if view_pages * layers > max_layers {
            return Err(GpuError::TooLarge(format!(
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
