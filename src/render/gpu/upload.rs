//! Packing the decoded model into the GPU layout, off the render thread.
//!
//! A term's maps are written straight into a staging buffer mapped at
//! creation (`MAP_WRITE | COPY_SRC`) by whichever thread decodes; the
//! render thread only records the buffer-to-texture copies between frames
//! ([`super::GpuModel::apply`]). Each term slot is packed and uploaded
//! once: a few large copies per term (one per page), never one call per
//! element. The buffer is dropped after the copies are submitted.

use super::GpuError;
use super::layout::{ElementGpu, GpuLayout, PageCopy, ViewCells, pack_slot, texture_limits};
use crate::model::{ElementMaps, Geometry};

const _: () = assert!(crate::render::atlas::ROW_ALIGN == wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);

/// One term slot, packed and ready to copy.
#[derive(Debug)]
pub struct TermUpload {
    /// The term slot (0-based).
    pub slot: u32,
    /// The staging buffer, unmapped.
    pub buffer: wgpu::Buffer,
    /// The copies out of it, their offsets after the scales (each
    /// element's luma record for this slot, then with chroma each one's
    /// [`super::layout::ChromaScale`], which the buffer starts with).
    pub copies: Vec<PageCopy>,
    /// With chroma: the distinct chroma view maps (cells) it needs.
    pub chroma: Option<u32>,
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
    /// The buffers' contents for `g`, with room for `layers` terms whose
    /// view maps keep `cells`.
    pub fn new(
        g: &Geometry,
        coarse: &[[f32; 3]],
        layers: u32,
        cells: ViewCells,
        limits: &wgpu::Limits,
    ) -> Result<GeometryData, GpuError> {
        let layout = GpuLayout::new(g, layers, cells, &texture_limits(limits))?;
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

/// Packs term slot `slot` of a model (its geometry and each element's
/// terms) into a new staging buffer on `device` (any thread).
pub fn pack_term(
    device: &wgpu::Device,
    layout: &GpuLayout,
    g: &Geometry,
    maps: &[ElementMaps],
    slot: usize,
) -> Result<TermUpload, GpuError> {
    // Mapped memory may be write-combined: pack into ordinary memory, then
    // copy it in with one write.
    let packed = pack_slot(layout, g, maps, slot);
    let luma: Vec<[f32; 4]> = packed.scales.iter().map(|s| s.luma()).collect();
    let mut bytes: Vec<u8> = bytemuck::cast_slice(&luma).to_vec();
    if packed.chroma.is_some() {
        let chroma: Vec<_> = packed.scales.iter().map(|s| s.chroma()).collect();
        bytes.extend_from_slice(bytemuck::cast_slice(&chroma));
    }
    bytes.extend_from_slice(&packed.bytes);
    let size = (bytes.len() as u64).max(wgpu::COPY_BUFFER_ALIGNMENT);
    bytes.resize(size as usize, 0);
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("lfm term staging"),
        size,
        usage: wgpu::BufferUsages::MAP_WRITE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: true,
    });
    match buffer.slice(..).get_mapped_range_mut() {
        Ok(mut view) => view.copy_from_slice(&bytes),
        Err(e) => return Err(GpuError::Device(format!("mapping a staging buffer: {e}"))),
    }
    buffer.unmap();
    Ok(TermUpload {
        slot: slot as u32,
        buffer,
        copies: packed.copies,
        chroma: packed.chroma,
    })
}
