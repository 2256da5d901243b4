//! Packing the decoded model into the GPU layout, off the render thread.
//!
//! A term's maps are written straight into a staging buffer mapped at
//! creation (`MAP_WRITE | COPY_SRC`) by whichever thread decodes; the
//! render thread only records the buffer-to-texture copies between frames
//! ([`super::GpuModel::apply`]). Each term slot is packed and uploaded
//! once: a few large copies per term (one per page), never one call per
//! element. The buffer is dropped after the copies are submitted.

use super::GpuError;
use super::layout::{ElementGpu, GpuLayout, NONE};
use crate::model::{ElementMaps, Geometry, texel_index};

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

/// One term slot, packed and ready to copy.
#[derive(Debug)]
pub struct TermUpload {
    /// The term slot (0-based).
    pub slot: u32,
    /// The staging buffer, unmapped.
    pub buffer: wgpu::Buffer,
    /// The copies out of it.
    pub copies: Vec<PageCopy>,
}

/// The geometry's buffers' contents.
#[derive(Debug, Clone)]
pub struct GeometryData {
    /// The layout they follow.
    pub layout: GpuLayout,
    /// Vertex positions; w holds the bits of the coarse colour, R | G << 8 |
    /// B << 16 (sRGB-encoded bytes) | 1 << 24, or 0 without a coarse level.
    pub positions: Vec<[f32; 4]>,
    /// Triangles in draw order.
    pub triangles: Vec<super::layout::TriangleGpu>,
    /// Element frames.
    pub elements: Vec<ElementGpu>,
    /// 0: YCrCb, 1: RGB.
    pub colour: u32,
    /// Whether the positions carry a coarse level.
    pub coarse: bool,
}

impl GeometryData {
    /// The buffers' contents for `g`, with room for `layers` terms.
    pub fn new(
        g: &Geometry,
        coarse: &[[f32; 3]],
        layers: u32,
        limits: &wgpu::Limits,
    ) -> Result<GeometryData, GpuError> {
        let layout = GpuLayout::new(g, layers, limits)?;
        let triangles = layout.triangles(g);
        let packed = |v: usize| -> f32 {
            let Some(c) = coarse.get(v) else {
                return f32::from_bits(0);
            };
            let q = c.map(|x| {
                (crate::model::linear_to_srgb(x.clamp(0.0, 1.0)) * 255.0)
                    .round()
                    .clamp(0.0, 255.0) as u32
            });
            f32::from_bits(q[0] | q[1] << 8 | q[2] << 16 | 1 << 24)
        };
        Ok(GeometryData {
            positions: g
                .positions
                .iter()
                .enumerate()
                .map(|(v, p)| [p.x, p.y, p.z, packed(v)])
                .collect(),
            elements: layout.elements(g),
            triangles,
            layout,
            coarse: coarse.len() == g.positions.len() && !coarse.is_empty(),
            colour: match g.colour {
                crate::model::ColourSpace::YCrCb => 0,
                crate::model::ColourSpace::Rgb => 1,
            },
        })
    }
}

fn pitch(width: u32, texel: u32) -> u32 {
    (width * texel).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
}

/// The copies term slot `slot` needs and the buffer size they take.
fn plan(layout: &GpuLayout, slot: u32, texel: u32) -> (Vec<PageCopy>, u64) {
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

/// Bytes per texel of a map format (RGBA32F or RGBA16F).
pub fn texel_bytes(f: wgpu::TextureFormat) -> u32 {
    if f == wgpu::TextureFormat::Rgba32Float {
        16
    } else {
        8
    }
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
fn pack(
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

/// Packs term slot `slot` of a model (its geometry and each element's
/// terms) into a new staging buffer on `device` (any thread).
pub fn pack_term(
    device: &wgpu::Device,
    layout: &GpuLayout,
    g: &Geometry,
    maps: &[ElementMaps],
    slot: usize,
) -> Result<TermUpload, GpuError> {
    let texel = texel_bytes(super::model::map_format(device));
    let (copies, size) = plan(layout, slot as u32, texel);
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("lfm term staging"),
        size: size.max(wgpu::COPY_BUFFER_ALIGNMENT),
        usage: wgpu::BufferUsages::MAP_WRITE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: true,
    });
    // Mapped memory may be write-combined: pack into ordinary memory, then
    // copy it in with one write.
    let mut bytes = vec![0u8; buffer.size() as usize];
    pack(layout, g, maps, slot, &copies, texel, &mut bytes);
    match buffer.slice(..).get_mapped_range_mut() {
        Ok(mut view) => view.copy_from_slice(&bytes),
        Err(e) => return Err(GpuError::Device(format!("mapping a staging buffer: {e}"))),
    }
    buffer.unmap();
    Ok(TermUpload {
        slot: slot as u32,
        buffer,
        copies,
    })
}
