//! Where the decoded model sits in the GPU renderer's textures, computed
//! from the geometry and the texture limits (not from the archive's atlas,
//! so a new archive layout is a new input here, never a new shader), the
//! packing of each term slot into those textures' bytes, and the
//! `#[repr(C)]` structs the shaders read. None of it needs a device, so the
//! fuzzers and the tests run it without one; [`super::gpu`] uploads what it
//! packs. Keep the structs in sync with `shaders/light_field.wgsl` and
//! `shaders/resolve.wgsl`.
//!
//! Maps stay at the archive's 8 bits and hold only the texels and cells a
//! map has: every map is quantised on its own range, its scale and bias
//! ([`MapScale`], per element and term slot) are applied in the shader, and
//! the shader does the spec's bilinear taps itself (a gather per surface
//! tap, four loads per view tap), so no texel is stored twice for the
//! hardware's filter. Surface maps: per
//! size group two 2D texture arrays, R8 for luma (channel 0) and RG8 for
//! chroma (channels 1 and 2), the latter only with layers for the term
//! slots that have chroma (by the paper's rule half of them). Each triangle
//! has three triangular patches of `s` texels a side (one per slot),
//! numbered `3·rank + slot`; two consecutive patches share an `s × (s + 1)`
//! rectangle, the first with texel (i, j) at column i, row j, the second
//! turned half a turn, at column s − 1 − i, row s − j. The rectangles are
//! laid row by row into pages of at most 4096 texels a side. Luma layer
//! `page · layers + slot` holds that page's term slot `slot`, term `slot +
//! 1`; chroma layer `slot · pages + page`. View maps: an R8 texture array
//! for all elements, element `e` in strip `e`, and an RG8 one holding each
//! term's distinct chroma view maps (the encoder's codebook shares them) in
//! strips laid alike, each element's strip in its [`ChromaScale`]. A strip is
//! `view_res` texels wide and holds the map's stored cells (those inside
//! the disc for archives of version 2 and later, every cell before) in the
//! spec's order, cell k at column k mod view_res, row k div view_res; the
//! shader finds a cell through [`GpuLayout::view_rows_table`].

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

/// Which cells of each view map the layout stores: the disc cells that
/// archives of version 2 store (the cells outside repeat the nearest disc
/// cell of their row, so a reader loses nothing), or every cell, for
/// version 1 archives, whose corners hold values of their own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewCells {
    /// The cells inside the view disc.
    Disc,
    /// All `view_res²` cells.
    Full,
}

impl ViewCells {
    /// What a decoded model's maps need: the disc cells when every view map
    /// outside the disc repeats its row's nearest disc cell, else every cell.
    pub fn of(g: &Geometry, maps: &[ElementMaps]) -> ViewCells {
        let n = g.view_res.max(1);
        let sources = crate::model::disc_sources(n);
        let cells = crate::model::disc_cells(n);
        let expands = |view: &[f32]| {
            view.len() != (n * n) as usize
                || sources.iter().enumerate().all(|(k, &src)| {
                    view[k].to_bits() == view[cells[src as usize] as usize].to_bits()
                })
        };
        let disc = maps
            .iter()
            .flat_map(|m| m.channels.iter().flatten())
            .all(|t| expands(&t.view));
        if disc {
            ViewCells::Disc
        } else {
            ViewCells::Full
        }
    }
}

/// One size group's place on the GPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GroupPlan {
    /// Texels per side.
    pub s: u32,
    /// First triangle of the group in draw order.
    pub start: u32,
    /// Triangles in the group.
    pub count: u32,
    /// Rectangles (two patches each) per page row.
    pub cols: u32,
    /// Rectangle rows per page.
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
        self.rows * (self.s + 1)
    }

    /// Where patch `q` lies: (page, x, y, turned), (x, y) its rectangle's
    /// top-left texel, `turned` for the second patch of the rectangle.
    pub fn patch(&self, q: u32) -> (u32, u32, u32, bool) {
        let per_page = self.cols * self.rows;
        let r = q / 2;
        let (page, r) = (r / per_page, r % per_page);
        (
            page,
            (r % self.cols) * self.s,
            (r / self.cols) * (self.s + 1),
            q % 2 == 1,
        )
    }

    /// The texel of page coordinates that holds texel (i, j) of a patch at
    /// (x, y), turned or not.
    pub fn texel(&self, (x, y, turned): (u32, u32, bool), i: u32, j: u32) -> (u32, u32) {
        if turned {
            (x + self.s - 1 - i, y + self.s - j)
        } else {
            (x + i, y + j)
        }
    }
}

/// Cells of `w × h` texels laid row by row into pages of at most `page_max`
/// a side: (columns, rows, pages).
fn grid(items: u32, w: u32, h: u32, page_max: u32) -> (u32, u32, u32) {
    let cols = (page_max / w).max(1).min(items.max(1));
    let rows = (page_max / h).max(1).min(items.div_ceil(cols).max(1));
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
    /// View maps are `view_res²`; a strip is this wide.
    pub view_res: u32,
    /// Which cells of a view map are stored.
    pub view_cells: ViewCells,
    /// Rows of a strip: the stored cells over `view_res`, rounded up.
    pub view_strip: u32,
    /// View strips per page row.
    pub view_cols: u32,
    /// View strip rows per page.
    pub view_rows: u32,
    /// View pages.
    pub view_pages: u32,
    /// Elements (one view strip and one [`MapScale`] per term slot each).
    pub element_count: u32,
}

/// Texture array layers allocated for `pages` pages of `layers` terms: at
/// least two, since a one-layer array binds as a plain 2D texture on GL.
pub fn array_layers(pages: u32, layers: u32) -> u32 {
    (pages * layers).max(2)
}

impl GpuLayout {
    /// The layout of `g` with room for `layers` terms and view maps of
    /// `cells`, or why the device cannot hold it.
    pub fn new(
        g: &Geometry,
        layers: u32,
        cells: ViewCells,
        limits: &TextureLimits,
    ) -> Result<GpuLayout, TooLarge> {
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
            if s + 1 > page_max {
                return Err(TooLarge(format!(
                    "size class {s} exceeds this GPU's {page_max}-texel textures"
                )));
            }
            let patches = 3 * tris.len() as u32;
            let (cols, rows, pages) = grid(patches.div_ceil(2), s, s + 1, page_max);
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
        let stored = match cells {
            ViewCells::Disc => crate::model::disc_cells(n).len() as u32,
            ViewCells::Full => n * n,
        };
        let view_strip = stored.div_ceil(n);
        if n > page_max || view_strip > page_max {
            return Err(TooLarge(format!(
                "view maps of {n}² exceed this GPU's {page_max}-texel textures"
            )));
        }
        let (view_cols, view_rows, view_pages) =
            grid(g.elements.len() as u32, n, view_strip, page_max);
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
            view_cells: cells,
            view_strip,
            view_cols,
            view_rows,
            view_pages,
            element_count: g.elements.len() as u32,
        })
    }

    /// The stored cells of a view map, in the order a strip holds them
    /// (row-major cell indices v · view_res + u).
    pub fn stored_cells(&self) -> Vec<u32> {
        let n = self.view_res;
        match self.view_cells {
            ViewCells::Disc => crate::model::disc_cells(n),
            ViewCells::Full => (0..n * n).collect(),
        }
    }

    /// Per row v of a view map: the first stored cell's column lo(v) (the
    /// last is view_res − 1 − lo(v), the disc being symmetric) and that
    /// cell's column and row in a strip, then zero. Cell (u, v) lies at
    /// strip position start(v) + clamp(u, lo, view_res − 1 − lo) − lo: the
    /// spec's expansion of a disc, found without a division.
    pub fn view_rows_table(&self) -> Vec<[u32; 4]> {
        let n = self.view_res;
        let cells = self.stored_cells();
        (0..n)
            .map(|v| {
                let start = cells.partition_point(|&c| c < v * n) as u32;
                [cells[start as usize] - v * n, start % n, start / n, 0]
            })
            .collect()
    }

    /// (page, x, y) of strip `e`'s top-left texel (element `e`'s luma view
    /// map, or distinct chroma view map `e`).
    pub fn view_cell(&self, e: u32) -> (u32, u32, u32) {
        let per_page = self.view_cols * self.view_rows;
        let (page, r) = (e / per_page, e % per_page);
        (
            page,
            (r % self.view_cols) * self.view_res,
            (r / self.view_cols) * self.view_strip,
        )
    }

    /// View page width and height in texels.
    pub fn view_size(&self) -> (u32, u32) {
        (
            self.view_cols * self.view_res,
            self.view_rows * self.view_strip,
        )
    }

    /// Texels of one term slot's surface maps (every size group's pages,
    /// an empty group's one texel included).
    pub fn surface_texels(&self) -> u64 {
        self.groups
            .iter()
            .map(|g| g.width().max(1) as u64 * g.height().max(1) as u64 * g.pages as u64)
            .sum()
    }

    /// Texels of one term slot's luma view maps.
    pub fn view_texels(&self) -> u64 {
        let (vw, vh) = self.view_size();
        vw as u64 * vh as u64 * self.view_pages as u64
    }

    /// Texels of one term slot's maps, luma: the view pages and every size
    /// group's pages.
    pub fn slot_texels(&self) -> u64 {
        self.surface_texels() + self.view_texels()
    }

    /// Height in texels of a chroma view texture that holds `cells`
    /// distinct chroma view maps (laid as the luma view strips are, so a
    /// strip's place does not depend on how many there are): the rows they
    /// fill, at least one, at most a page.
    pub fn chroma_view_height(&self, cells: u32) -> u32 {
        cells
            .div_ceil(self.view_cols.max(1))
            .clamp(1, self.view_rows.max(1))
            * self.view_strip
    }

    /// Bytes of the textures this layout takes with `chroma` term slots
    /// holding chroma and chroma view textures `chroma_view_height` texels
    /// high: a byte a texel per slot for luma, two per chroma texel.
    pub fn texture_bytes(&self, chroma: u32, chroma_view_height: u32) -> u64 {
        let (vw, _) = self.view_size();
        let chroma_view = vw as u64 * chroma_view_height as u64 * self.view_pages as u64;
        self.slot_texels() * self.layers as u64
            + 2 * (self.surface_texels() + chroma_view) * chroma as u64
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
                    let (p, x, y, turned) = grp.patch(3 * rank + k as u32);
                    origin[k] = x | (turned as u32) << TURNED_BIT | (y << 16);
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

/// The bit of [`TriangleGpu::origin`] that marks a turned patch (x and y
/// are below [`PAGE_MAX`] = 2¹², so bits 12–15 are free).
pub const TURNED_BIT: u32 = 15;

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
    /// View map side, and the width of a view strip.
    pub view_res: u32,
    /// 0: YCrCb, 1: RGB.
    pub colour: u32,
    /// 0: float target (alpha = coverage), 1: display.
    pub mode: u32,
    /// Terms drawn.
    pub terms: u32,
    /// Terms one draw adds (1: one pass per term).
    pub batch: u32,
    /// Term slots whose chroma textures are uploaded (from the first).
    pub chroma_terms: u32,
    /// View pages (chroma view layer = slot · view_pages + page).
    pub view_pages: u32,
    /// Elements (the records of element e, slot t are at t · elements + e).
    pub elements: u32,
    /// Padding.
    pub _pad: [u32; 3],
}

/// One size group's uniform (`Group` in the shader).
#[repr(C, align(16))]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct GroupUniform {
    /// Texels per side.
    pub s: u32,
    /// Pages (chroma layer = slot · pages + page).
    pub pages: u32,
    /// 1 / the atlas's width and height (the shader's gathers).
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
    /// Per slot, its patch's rectangle's top-left texel and whether it is
    /// the rectangle's turned patch: x | turned << [`TURNED_BIT`] | y << 16.
    pub origin: [u32; 3],
    /// Per slot, its patch's page.
    pub page: [u32; 3],
    /// Padding.
    pub _pad: [u32; 4],
}

/// One element (`Element` in the shader): its frame's x and y axes and
/// where its luma view strips sit.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ElementGpu {
    /// Frame x (w unused).
    pub x: [f32; 4],
    /// Frame y (w unused).
    pub y: [f32; 4],
    /// View strip: top-left x, y, page, unused.
    pub cell: [u32; 4],
}

const _: () = assert!(std::mem::size_of::<FrameUniform>() == 144);
const _: () = assert!(std::mem::size_of::<GroupUniform>() == 16);
const _: () = assert!(std::mem::size_of::<TriangleGpu>() == 64);
const _: () = assert!(std::mem::size_of::<ElementGpu>() == 48);

/// Which texture a copy fills: luma (channel 0: Y, or R for RGB models,
/// one byte a texel) or chroma (channels 1 and 2, two bytes), of the view
/// maps or of one size group's surface maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Plane {
    /// `None`: the view maps; `Some(g)`: size group `g`'s surface maps.
    pub group: Option<usize>,
    /// Channels 1 and 2 rather than channel 0.
    pub chroma: bool,
}

impl Plane {
    /// Bytes per texel: R8 for luma, RG8 for chroma.
    pub fn texel_bytes(self) -> u32 {
        if self.chroma { 2 } else { 1 }
    }
}

/// Where one page's layer lies in a staging buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PageCopy {
    /// The texture.
    pub plane: Plane,
    /// Array layer: `page · layers + slot` in a luma texture, `slot · pages`
    /// plus `page` in a chroma one (so that its layers grow at the end as
    /// terms with chroma arrive).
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

/// Per element and term slot, each map's dequantisation: per channel (Y,
/// Cr, Cb, or R, G, B) the surface map's scale and bias, then the view
/// map's, a stored byte q reading as `bias + scale · q / 255`. A channel
/// without that term has zeros, so it adds nothing. The GPU holds channel 0
/// of every slot ([`MapScale::luma`], a vec4 in the shader's `scales`) and
/// the rest only for the slots with chroma ([`ChromaScale`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MapScale {
    /// Per channel: surface scale, surface bias, view scale, view bias.
    pub channel: [[f32; 4]; 3],
    /// The element's chroma view map among the slot's distinct ones: its
    /// strip's top-left texel (x | y << 16), its page, unused, unused.
    pub chroma_cell: [u32; 4],
}

impl MapScale {
    /// Channel 0's record, as the shader's `scales` holds it.
    pub fn luma(&self) -> [f32; 4] {
        self.channel[0]
    }

    /// Channels 1 and 2 and the chroma view strip, as the shader's
    /// `chroma_scales` holds them.
    pub fn chroma(&self) -> ChromaScale {
        ChromaScale {
            cr: self.channel[1],
            cb: self.channel[2],
            cell: self.chroma_cell,
        }
    }
}

/// One element's chroma record in a slot with chroma (`ChromaScale` in the
/// shader).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct ChromaScale {
    /// Cr (or G): surface scale, surface bias, view scale, view bias.
    pub cr: [f32; 4],
    /// Cb (or B), the same.
    pub cb: [f32; 4],
    /// The chroma view strip: top-left texel (x | y << 16), page, unused, unused.
    pub cell: [u32; 4],
}

/// Bytes of one element's luma record in one term slot.
pub const LUMA_SCALE_BYTES: u64 = 16;
/// Bytes of one element's chroma record in one term slot with chroma.
pub const CHROMA_SCALE_BYTES: u64 = std::mem::size_of::<ChromaScale>() as u64;

const _: () = assert!(CHROMA_SCALE_BYTES == 48);

fn pitch(width: u32, texel: u32) -> u32 {
    (width * texel).next_multiple_of(ROW_ALIGN)
}

/// The copies term slot `slot` needs and the buffer size they take; with
/// `chroma` = Some(distinct chroma view maps), the chroma ones too.
pub fn plan(layout: &GpuLayout, slot: u32, chroma: Option<u32>) -> (Vec<PageCopy>, u64) {
    let mut copies = Vec::new();
    let mut offset = 0u64;
    // Slot-major chroma layers over every page the layout has, copied only
    // for the pages that hold something.
    let mut add = |plane: Plane, pages: u32, copied: u32, w: u32, h: u32| {
        for page in 0..copied {
            let bytes_per_row = pitch(w, plane.texel_bytes());
            copies.push(PageCopy {
                plane,
                layer: if plane.chroma {
                    slot * pages + page
                } else {
                    page * layout.layers + slot
                },
                offset,
                bytes_per_row,
                width: w,
                height: h,
            });
            offset += bytes_per_row as u64 * h as u64;
        }
    };
    let (vw, vh) = layout.view_size();
    let luma_view = Plane {
        group: None,
        chroma: false,
    };
    add(luma_view, layout.view_pages, layout.view_pages, vw, vh);
    if let Some(cells) = chroma {
        let per_page = (layout.view_cols * layout.view_rows).max(1);
        add(
            Plane {
                group: None,
                chroma: true,
            },
            layout.view_pages,
            cells.div_ceil(per_page).clamp(1, layout.view_pages),
            vw,
            layout.chroma_view_height(cells),
        );
    }
    for (gi, g) in layout.groups.iter().enumerate() {
        if g.count == 0 {
            continue;
        }
        for c in [false, true] {
            if c && chroma.is_none() {
                continue;
            }
            let plane = Plane {
                group: Some(gi),
                chroma: c,
            };
            add(plane, g.pages, g.pages, g.width(), g.height());
        }
    }
    (copies, offset)
}

/// 8-bit affine quantisation of one map onto its own range: (scale, bias)
/// with `value ≈ bias + scale · q / 255`, over the finite values (none: zero
/// scale and bias). A view map decoded from an archive is already on such a
/// grid, so its bytes come back as stored where the writer used the full
/// range; a surface map spans its element's triangles, each of which the
/// archive quantises on its own grid, so those values move by at most half
/// a step of this one.
fn range_of(values: &[f32]) -> (f32, f32) {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if lo.is_finite() && hi.is_finite() {
        (hi - lo, lo)
    } else {
        (0.0, 0.0)
    }
}

fn quantise(v: f32, (scale, bias): (f32, f32)) -> u8 {
    if scale > 0.0 {
        ((v - bias) / scale * 255.0).round().clamp(0.0, 255.0) as u8
    } else {
        0
    }
}

/// Whether any element has a chroma (channel 1 or 2) term in slot `slot`.
pub fn slot_has_chroma(maps: &[ElementMaps], slot: usize) -> bool {
    maps.iter()
        .any(|m| m.channels[1].len() > slot || m.channels[2].len() > slot)
}

/// One term slot, packed: the copies, their bytes, and each element's
/// dequantisation for this slot (indexed by element).
#[derive(Debug, Clone)]
pub struct PackedSlot {
    /// The copies out of `bytes`.
    pub copies: Vec<PageCopy>,
    /// The staging bytes.
    pub bytes: Vec<u8>,
    /// Per element, its maps' scale and bias in this slot.
    pub scales: Vec<MapScale>,
    /// With chroma (its chroma textures written): the distinct chroma view
    /// maps, which the chroma view texture needs cells for.
    pub chroma: Option<u32>,
}

/// Term slot `slot` of a model (each element's `slot`-th term per channel,
/// zero where a channel has fewer) packed as [`plan`] lays it: every map
/// quantised to 8 bits on its own range.
pub fn pack_slot(
    layout: &GpuLayout,
    g: &Geometry,
    maps: &[ElementMaps],
    slot: usize,
) -> PackedSlot {
    let chroma = slot_has_chroma(maps, slot);
    let n = layout.view_res;
    let mut scales: Vec<MapScale> = (0..layout.element_count as usize)
        .map(|e| {
            let mut r = MapScale::default();
            let Some(m) = maps.get(e) else {
                return r;
            };
            for c in 0..3 {
                if let Some(t) = m.channels[c].get(slot) {
                    let (ss, sb) = range_of(&t.surface);
                    let (vs, vb) = range_of(&t.view);
                    r.channel[c] = [ss, sb, vs, vb];
                }
            }
            r
        })
        .collect();
    // Each view map at 8 bits; chroma ones kept once per distinct content
    // (bytes and scales): the encoder's codebook shares them, so a slot has
    // a few dozen where it has thousands of elements.
    let stored = layout.stored_cells();
    let view_bytes = |e: usize, c: usize| -> Option<Vec<u8>> {
        let t = maps.get(e)?.channels[c].get(slot)?;
        let sb = (scales[e].channel[c][2], scales[e].channel[c][3]);
        Some(
            stored
                .iter()
                .map(|&k| quantise(t.view.get(k as usize).copied().unwrap_or(0.0), sb))
                .collect(),
        )
    };
    let mut distinct: Vec<[Option<Vec<u8>>; 2]> = Vec::new();
    let mut chroma_cells = vec![[0u32; 4]; scales.len()];
    if chroma {
        let mut seen: std::collections::HashMap<(Vec<u8>, [u32; 4]), u32> = Default::default();
        for e in 0..scales.len() {
            let cr = view_bytes(e, 1);
            let cb = view_bytes(e, 2);
            if cr.is_none() && cb.is_none() {
                continue;
            }
            let r = &scales[e].channel;
            let key_scales = [r[1][2], r[1][3], r[2][2], r[2][3]].map(f32::to_bits);
            let mut key = cr.clone().unwrap_or_default();
            key.extend(cb.iter().flatten());
            key.push(cr.is_some() as u8 | (cb.is_some() as u8) << 1);
            let next = distinct.len() as u32;
            let cell = *seen.entry((key, key_scales)).or_insert_with(|| {
                distinct.push([cr, cb]);
                next
            });
            let (page, x, y) = layout.view_cell(cell);
            chroma_cells[e] = [x | (y << 16), page, 0, 0];
        }
    }
    let (copies, size) = plan(layout, slot as u32, chroma.then_some(distinct.len() as u32));
    let mut out = vec![0u8; size as usize];
    let first_page = |plane: Plane| copies.iter().position(|c| c.plane == plane);
    // Writes channel `c`'s byte of texel (x, y) of a page.
    let put = |out: &mut [u8], copy: &PageCopy, x: u32, y: u32, c: usize, q: u8| {
        let texel = copy.plane.texel_bytes() as u64;
        let lane = if copy.plane.chroma { c - 1 } else { 0 } as u64;
        out[(copy.offset + y as u64 * copy.bytes_per_row as u64 + x as u64 * texel + lane)
            as usize] = q;
    };
    let put_cell = |out: &mut [u8], page0: usize, cell: u32, c: usize, q: &[u8]| {
        let (page, ox, oy) = layout.view_cell(cell);
        let copy = &copies[page0 + page as usize];
        for (k, &q) in q.iter().enumerate() {
            let k = k as u32;
            put(out, copy, ox + k % n, oy + k / n, c, q);
        }
    };
    let luma_view = first_page(Plane {
        group: None,
        chroma: false,
    })
    .expect("the plan has the luma view pages");
    for e in 0..scales.len() {
        if let Some(q) = view_bytes(e, 0) {
            put_cell(&mut out, luma_view, e as u32, 0, &q);
        }
    }
    if let Some(chroma_view) = first_page(Plane {
        group: None,
        chroma: true,
    }) {
        for (cell, maps) in distinct.iter().enumerate() {
            for (i, q) in maps.iter().enumerate() {
                if let Some(q) = q {
                    put_cell(&mut out, chroma_view, cell as u32, i + 1, q);
                }
            }
        }
    }
    let channels = if chroma { 0..3 } else { 0..1 };
    for (gi, grp) in layout.groups.iter().enumerate() {
        if grp.count == 0 {
            continue;
        }
        let s = grp.s;
        for c in channels.clone() {
            let Some(page0) = first_page(Plane {
                group: Some(gi),
                chroma: c > 0,
            }) else {
                continue;
            };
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
                    let Some(term) = maps.get(e as usize).and_then(|m| m.channels[c].get(slot))
                    else {
                        continue;
                    };
                    let sb = (
                        scales[e as usize].channel[c][0],
                        scales[e as usize].channel[c][1],
                    );
                    let (page, ox, oy, turned) = grp.patch(3 * rank + k as u32);
                    let copy = &copies[page0 + page as usize];
                    for j in 0..s {
                        for i in 0..s - j {
                            let at = off as usize + texel_index(s, i, j) as usize;
                            let v = term.surface.get(at).copied().unwrap_or(0.0);
                            let (x, y) = grp.texel((ox, oy, turned), i, j);
                            put(&mut out, copy, x, y, c, quantise(v, sb));
                        }
                    }
                }
            }
        }
    }
    for (r, c) in scales.iter_mut().zip(chroma_cells) {
        r.chroma_cell = c;
    }
    PackedSlot {
        copies,
        bytes: out,
        scales,
        chroma: chroma.then_some(distinct.len() as u32),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_view_rows_table_finds_every_cell_of_the_expanded_map() {
        for n in [1u32, 2, 3, 4, 7, 16, 20] {
            let sources = crate::model::disc_sources(n);
            for cells in [ViewCells::Disc, ViewCells::Full] {
                let stored = match cells {
                    ViewCells::Disc => crate::model::disc_cells(n),
                    ViewCells::Full => (0..n * n).collect(),
                };
                let table = GpuLayout {
                    groups: vec![],
                    order: vec![],
                    layers: 1,
                    view_res: n,
                    view_cells: cells,
                    view_strip: (stored.len() as u32).div_ceil(n),
                    view_cols: 1,
                    view_rows: 1,
                    view_pages: 1,
                    element_count: 0,
                }
                .view_rows_table();
                for v in 0..n {
                    let [lo, col, row, _] = table[v as usize];
                    for u in 0..n {
                        // The shader's rule: clamp onto the row, then wrap once.
                        let x = col + u.clamp(lo, n - 1 - lo) - lo;
                        let (x, y) = if x >= n { (x - n, row + 1) } else { (x, row) };
                        let want = match cells {
                            ViewCells::Disc => sources[(v * n + u) as usize],
                            ViewCells::Full => v * n + u,
                        };
                        assert_eq!(y * n + x, want, "n {n} {cells:?} cell ({u}, {v})");
                    }
                }
            }
        }
    }
}
