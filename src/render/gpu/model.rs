//! The model on the GPU: buffers written once from the geometry, texture
//! arrays allocated once at full size, and each term slot copied in once.

use super::GpuError;
use super::layout::{GpuLayout, GroupUniform, array_layers, map_format, texel_bytes};
use super::pipelines::Layouts;
use super::upload::{GeometryData, TermUpload};
use wgpu::util::DeviceExt;

/// One size group's textures.
#[derive(Debug)]
struct GroupGpu {
    texture: wgpu::Texture,
    bind: wgpu::BindGroup,
}

/// The model's GPU resources.
#[derive(Debug)]
pub struct GpuModel {
    layout: GpuLayout,
    colour: u32,
    model_bind: wgpu::BindGroup,
    view_texture: wgpu::Texture,
    groups: Vec<GroupGpu>,
    uploaded: Vec<bool>,
    uploads: usize,
    bytes: u64,
}

fn map_texture(device: &wgpu::Device, label: &str, w: u32, h: u32, layers: u32) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: w.max(1),
            height: h.max(1),
            depth_or_array_layers: layers,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: map_format(device),
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    })
}

fn array_view(t: &wgpu::Texture) -> wgpu::TextureView {
    t.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    })
}

impl GpuModel {
    /// Allocates everything for `data` (textures at full size, zero terms).
    /// Out-of-memory and validation failures come back as errors.
    pub fn new(
        device: &wgpu::Device,
        layouts: &Layouts,
        data: &GeometryData,
    ) -> Result<GpuModel, GpuError> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let scope2 = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let model = Self::create(device, layouts, data);
        let validation = pollster::block_on(scope2.pop());
        let oom = pollster::block_on(scope.pop());
        if let Some(e) = oom.or(validation) {
            return Err(GpuError::Device(format!(
                "allocating the model ({} MiB of textures): {e}",
                data.layout.texture_bytes() >> 20
            )));
        }
        Ok(model)
    }

    fn create(device: &wgpu::Device, layouts: &Layouts, data: &GeometryData) -> GpuModel {
        let l = &data.layout;
        // Storage buffers may not be empty: an empty model gets one zeroed record.
        let storage = |label: &str, bytes: &[u8], min: usize| {
            let mut v = bytes.to_vec();
            if v.is_empty() {
                v.resize(min, 0);
            }
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: &v,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let positions = storage("lfm positions", bytemuck::cast_slice(&data.positions), 16);
        let triangles = storage("lfm triangles", bytemuck::cast_slice(&data.triangles), 32);
        let elements = storage("lfm elements", bytemuck::cast_slice(&data.elements), 32);
        let (vw, vh) = l.view_size();
        let view_texture = map_texture(
            device,
            "lfm view maps",
            vw,
            vh,
            array_layers(l.view_pages, l.layers),
        );
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("lfm maps"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let model_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("lfm model"),
            layout: &layouts.model,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: positions.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: triangles.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: elements.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&array_view(&view_texture)),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: wgpu::BindingResource::Sampler(&sampler),
                },
            ],
        });
        let groups = l
            .groups
            .iter()
            .map(|g| {
                // An empty group is never drawn; it keeps a minimal texture so
                // indices stay aligned with the size classes.
                let (w, h) = if g.count == 0 {
                    (1, 1)
                } else {
                    (g.width(), g.height())
                };
                let texture = map_texture(
                    device,
                    "lfm surface maps",
                    w,
                    h,
                    array_layers(g.pages, l.layers),
                );
                let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("lfm size group"),
                    contents: bytemuck::bytes_of(&GroupUniform {
                        s: g.s,
                        _pad: 0,
                        texel: [1.0 / w.max(1) as f32, 1.0 / h.max(1) as f32],
                    }),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("lfm size group"),
                    layout: &layouts.group,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: uniform.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: wgpu::BindingResource::TextureView(&array_view(&texture)),
                        },
                    ],
                });
                GroupGpu { texture, bind }
            })
            .collect();
        let bytes = l.texture_bytes() / 16 * texel_bytes(map_format(device)) as u64
            + (std::mem::size_of_val(data.positions.as_slice())
                + std::mem::size_of_val(data.triangles.as_slice())
                + std::mem::size_of_val(data.elements.as_slice())) as u64;
        GpuModel {
            layout: l.clone(),
            colour: data.colour,
            model_bind,
            view_texture,
            groups,
            uploaded: vec![false; l.layers as usize],
            uploads: 0,
            bytes,
        }
    }

    /// Records the copies of a packed term slot. The feed packs slot k − 1
    /// once, when term k completes.
    pub fn apply(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        up: &TermUpload,
    ) -> Result<(), GpuError> {
        let slot = up.slot as usize;
        match self.uploaded.get(slot) {
            None => {
                return Err(GpuError::Model(format!(
                    "term slot {slot} is beyond the {} allocated",
                    self.uploaded.len()
                )));
            }
            Some(true) => {
                return Err(GpuError::Model(format!(
                    "term slot {slot} was already uploaded"
                )));
            }
            Some(false) => {}
        }
        for c in &up.copies {
            let texture = match c.group {
                None => &self.view_texture,
                Some(g) => &self.groups[g].texture,
            };
            encoder.copy_buffer_to_texture(
                wgpu::TexelCopyBufferInfo {
                    buffer: &up.buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: c.offset,
                        bytes_per_row: Some(c.bytes_per_row),
                        rows_per_image: Some(c.height),
                    },
                },
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d {
                        x: 0,
                        y: 0,
                        z: c.layer,
                    },
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::Extent3d {
                    width: c.width,
                    height: c.height,
                    depth_or_array_layers: 1,
                },
            );
        }
        self.uploaded[slot] = true;
        self.uploads += 1;
        Ok(())
    }

    /// Term slots uploaded from the first: the terms that can be drawn.
    pub fn terms_ready(&self) -> usize {
        self.uploaded.iter().take_while(|&&u| u).count()
    }

    /// Slot uploads recorded so far (one per term).
    pub fn uploads(&self) -> usize {
        self.uploads
    }

    /// Term slots allocated.
    pub fn term_slots(&self) -> usize {
        self.uploaded.len()
    }

    /// Bytes of GPU memory one term slot's maps take (every slot is
    /// allocated with the geometry).
    pub fn term_bytes(&self) -> u64 {
        let l = &self.layout;
        let (vw, vh) = l.view_size();
        let mut texels = vw as u64 * vh as u64 * l.view_pages as u64;
        for g in &l.groups {
            texels += g.width() as u64 * g.height() as u64 * g.pages as u64;
        }
        texels * texel_bytes(wgpu::TextureFormat::Rgba16Float) as u64
    }

    /// Bytes of GPU memory the model holds (textures and buffers).
    pub fn gpu_bytes(&self) -> u64 {
        self.bytes
    }

    /// The layout.
    pub fn layout(&self) -> &GpuLayout {
        &self.layout
    }

    pub(super) fn colour(&self) -> u32 {
        self.colour
    }

    pub(super) fn model_bind(&self) -> &wgpu::BindGroup {
        &self.model_bind
    }

    pub(super) fn group_bind(&self, g: usize) -> &wgpu::BindGroup {
        &self.groups[g].bind
    }
}
