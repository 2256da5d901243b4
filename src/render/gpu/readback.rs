//! Reading a float target back: rows padded to 256 bytes on the GPU,
//! unpadded here, as linear RGB per pixel (`None` where alpha is 0).

use super::GpuError;

/// A float render target that can be copied out.
pub struct FloatTarget {
    /// The texture.
    pub texture: wgpu::Texture,
    /// Its view.
    pub view: wgpu::TextureView,
    /// Width and height.
    pub size: (u32, u32),
}

/// Format of [`FloatTarget`].
pub const FLOAT_TARGET: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;

impl FloatTarget {
    /// A `w × h` target.
    pub fn new(device: &wgpu::Device, w: u32, h: u32) -> FloatTarget {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("lfm float target"),
            size: wgpu::Extent3d {
                width: w.max(1),
                height: h.max(1),
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: FLOAT_TARGET,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        FloatTarget {
            texture,
            view,
            size: (w.max(1), h.max(1)),
        }
    }

    /// Copies the target out after `encoder`'s commands (submitted here).
    pub fn read(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: wgpu::CommandEncoder,
    ) -> Result<Vec<Option<[f32; 3]>>, GpuError> {
        let bytes = read_texture(device, queue, encoder, &self.texture, 16)?;
        Ok(bytes
            .chunks_exact(16)
            .map(|px| {
                let f = |i: usize| f32::from_le_bytes([px[i], px[i + 1], px[i + 2], px[i + 3]]);
                (f(12) > 0.5).then(|| [f(0), f(4), f(8)])
            })
            .collect())
    }
}

/// Copies `texture` (`pixel` bytes a texel, `COPY_SRC`) out after
/// `encoder`'s commands (submitted here): its rows unpadded, top first.
pub fn read_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    mut encoder: wgpu::CommandEncoder,
    texture: &wgpu::Texture,
    pixel: u32,
) -> Result<Vec<u8>, GpuError> {
    let (w, h) = (texture.width(), texture.height());
    let row = (w * pixel).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("lfm readback"),
        size: row as u64 * h as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
    queue.submit([encoder.finish()]);
    let (tx, rx) = std::sync::mpsc::channel();
    buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::Device(format!("waiting for the frame: {e}")))?;
    rx.recv()
        .map_err(|_| GpuError::Device("the readback was dropped".into()))?
        .map_err(|e| GpuError::Device(format!("mapping the readback: {e}")))?;
    let data = buffer
        .slice(..)
        .get_mapped_range()
        .map_err(|e| GpuError::Device(format!("reading the readback: {e}")))?;
    let mut out = Vec::with_capacity((w * h * pixel) as usize);
    for y in 0..h as usize {
        out.extend_from_slice(&data[y * row as usize..][..(w * pixel) as usize]);
    }
    Ok(out)
}
