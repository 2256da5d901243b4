//! The model on the GPU: buffers written once from the geometry, texture
//! arrays allocated once (luma at full size; chroma grown as the term slots
//! that carry it arrive), and each term slot copied in once, at the 8 bits
//! the archive stores.

use super::GpuError;
use super::layout::{CHROMA_SCALE_BYTES, GpuLayout, GroupUniform, LUMA_SCALE_BYTES, array_layers};
use super::pipelines::Layouts;
use super::upload::{GeometryData, TermUpload};
use wgpu::util::DeviceExt;

/// One size group's textures.
#[derive(Debug)]
struct GroupGpu {
    luma: wgpu::Texture,
    chroma: wgpu::Texture,
    uniform: wgpu::Buffer,
    bind: wgpu::BindGroup,
}

/// The model's GPU resources.
#[derive(Debug)]
pub struct GpuModel {
    layout: GpuLayout,
    colour: u32,
    /// Positions, triangles, elements and the view rows table.
    buffers: [wgpu::Buffer; 4],
    /// Per slot and element, the luma record.
    scales: wgpu::Buffer,
    /// Per slot below `chroma_cap` and element, the chroma record.
    chroma_scales: wgpu::Buffer,
    /// Nearest, for the surface taps' gathers.
    sampler: wgpu::Sampler,
    model_bind: wgpu::BindGroup,
    view_luma: wgpu::Texture,
    view_chroma: wgpu::Texture,
    groups: Vec<GroupGpu>,
    /// Term slots the chroma textures have layers for.
    chroma_cap: u32,
    /// Height of the chroma view texture (distinct chroma view maps take
    /// the cells of a few rows).
    chroma_view_height: u32,
    uploaded: Vec<bool>,
    /// Per uploaded slot, whether it carried chroma.
    chroma: Vec<bool>,
    uploads: usize,
    /// Bytes of the geometry's buffers.
    buffer_bytes: u64,
}

const LUMA: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
const CHROMA: wgpu::TextureFormat = wgpu::TextureFormat::Rg8Unorm;

fn map_texture(
    device: &wgpu::Device,
    label: &str,
    format: wgpu::TextureFormat,
    (w, h): (u32, u32),
    layers: u32,
) -> wgpu::Texture {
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
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_DST
            | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    })
}

fn array_view(t: &wgpu::Texture) -> wgpu::TextureView {
    t.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    })
}

/// A size group's page size (an empty group keeps a minimal texture so
/// indices stay aligned with the size classes; it is never drawn).
fn group_size(g: &super::layout::GroupPlan) -> (u32, u32) {
    if g.count == 0 {
        (1, 1)
    } else {
        (g.width(), g.height())
    }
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
                data.layout.texture_bytes(0, 0) >> 20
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
        let buffers = [
            storage("lfm positions", bytemuck::cast_slice(&data.positions), 16),
            storage("lfm triangles", bytemuck::cast_slice(&data.triangles), 32),
            storage("lfm elements", bytemuck::cast_slice(&data.elements), 32),
            storage(
                "lfm view rows",
                bytemuck::cast_slice(&l.view_rows_table()),
                8,
            ),
        ];
        let scale_bytes =
            (l.layers as u64 * l.element_count as u64 * LUMA_SCALE_BYTES).max(LUMA_SCALE_BYTES);
        let scales = scale_buffer(device, "lfm map scales (luma)", scale_bytes);
        let chroma_scales = scale_buffer(device, "lfm map scales (chroma)", CHROMA_SCALE_BYTES);
        let view = l.view_size();
        let view_luma = map_texture(
            device,
            "lfm view maps (luma)",
            LUMA,
            view,
            array_layers(l.view_pages, l.layers),
        );
        let chroma_view_height = l.chroma_view_height(1);
        let view_chroma = map_texture(
            device,
            "lfm view maps (chroma)",
            CHROMA,
            (view.0, chroma_view_height),
            2,
        );
        let groups = l
            .groups
            .iter()
            .map(|g| {
                let size = group_size(g);
                let luma = map_texture(
                    device,
                    "lfm surface maps (luma)",
                    LUMA,
                    size,
                    array_layers(g.pages, l.layers),
                );
                let chroma = map_texture(device, "lfm surface maps (chroma)", CHROMA, size, 2);
                let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("lfm size group"),
                    contents: bytemuck::bytes_of(&GroupUniform {
                        s: g.s,
                        pages: g.pages,
                        texel: [1.0 / size.0 as f32, 1.0 / size.1 as f32],
                    }),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let bind = group_bind(device, layouts, &uniform, &luma, &chroma);
                GroupGpu {
                    luma,
                    chroma,
                    uniform,
                    bind,
                }
            })
            .collect();
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("lfm surface gathers"),
            ..Default::default()
        });
        let model_bind = model_bind(
            device,
            layouts,
            &buffers,
            [&scales, &chroma_scales],
            &sampler,
            &view_luma,
            &view_chroma,
        );
        let buffer_bytes = buffers.iter().map(|b| b.size()).sum::<u64>() + scale_bytes;
        GpuModel {
            layout: l.clone(),
            colour: data.colour,
            buffers,
            scales,
            chroma_scales,
            sampler,
            model_bind,
            view_luma,
            view_chroma,
            groups,
            chroma_cap: 0,
            chroma_view_height,
            uploaded: vec![false; l.layers as usize],
            chroma: vec![false; l.layers as usize],
            uploads: 0,
            buffer_bytes,
        }
    }

    /// Gives the chroma textures layers for `cap` term slots, and the
    /// chroma view texture `view_height` rows of texels, keeping what is
    /// there (chroma layers are slot-major and a view cell's place does not
    /// depend on the texture's height, so the old texels are a corner of
    /// the new).
    fn grow_chroma(
        &mut self,
        device: &wgpu::Device,
        layouts: &Layouts,
        encoder: &mut wgpu::CommandEncoder,
        cap: u32,
        view_height: u32,
    ) {
        let old = self.chroma_cap;
        if cap > old {
            let row = self.layout.element_count as u64 * CHROMA_SCALE_BYTES;
            let new = scale_buffer(
                device,
                "lfm map scales (chroma)",
                (cap as u64 * row).max(CHROMA_SCALE_BYTES),
            );
            if old > 0 && row > 0 {
                encoder.copy_buffer_to_buffer(&self.chroma_scales, 0, &new, 0, old as u64 * row);
            }
            self.chroma_scales = new;
        }
        let mut grow =
            |t: &wgpu::Texture, label: &str, old_size: (u32, u32), size: (u32, u32), pages: u32| {
                let new = map_texture(device, label, CHROMA, size, array_layers(pages, cap));
                if old > 0 {
                    encoder.copy_texture_to_texture(
                        t.as_image_copy(),
                        new.as_image_copy(),
                        wgpu::Extent3d {
                            width: old_size.0.max(1),
                            height: old_size.1.max(1),
                            depth_or_array_layers: pages * old,
                        },
                    );
                }
                new
            };
        let l = &self.layout;
        let vw = l.view_size().0;
        self.view_chroma = grow(
            &self.view_chroma,
            "lfm view maps (chroma)",
            (vw, self.chroma_view_height),
            (vw, view_height),
            l.view_pages,
        );
        self.chroma_view_height = view_height;
        if cap > old {
            for (g, plan) in self.groups.iter_mut().zip(&l.groups) {
                let size = group_size(plan);
                g.chroma = grow(
                    &g.chroma,
                    "lfm surface maps (chroma)",
                    size,
                    size,
                    plan.pages,
                );
                g.bind = group_bind(device, layouts, &g.uniform, &g.luma, &g.chroma);
            }
        }
        self.model_bind = model_bind(
            device,
            layouts,
            &self.buffers,
            [&self.scales, &self.chroma_scales],
            &self.sampler,
            &self.view_luma,
            &self.view_chroma,
        );
        self.chroma_cap = cap;
    }

    /// Records the copies of a packed term slot (growing the chroma
    /// textures first when the slot has chroma beyond them). The feed packs
    /// slot k − 1 once, when term k completes.
    pub fn apply(
        &mut self,
        device: &wgpu::Device,
        layouts: &Layouts,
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
        if let Some(cells) = up.chroma {
            let height = self.layout.chroma_view_height(cells);
            if up.slot >= self.chroma_cap || height > self.chroma_view_height {
                let cap = self.chroma_cap.max(up.slot + 1);
                let height = height.max(self.chroma_view_height);
                self.grow_chroma(device, layouts, encoder, cap, height);
            }
        }
        let e = self.layout.element_count as u64;
        let luma = e * LUMA_SCALE_BYTES;
        let chroma = if up.chroma.is_some() {
            e * CHROMA_SCALE_BYTES
        } else {
            0
        };
        if luma > 0 {
            encoder.copy_buffer_to_buffer(&up.buffer, 0, &self.scales, up.slot as u64 * luma, luma);
        }
        if chroma > 0 {
            encoder.copy_buffer_to_buffer(
                &up.buffer,
                luma,
                &self.chroma_scales,
                up.slot as u64 * chroma,
                chroma,
            );
        }
        let scale_bytes = luma + chroma;
        for c in &up.copies {
            let texture = match (c.plane.group, c.plane.chroma) {
                (None, false) => &self.view_luma,
                (None, true) => &self.view_chroma,
                (Some(g), false) => &self.groups[g].luma,
                (Some(g), true) => &self.groups[g].chroma,
            };
            encoder.copy_buffer_to_texture(
                wgpu::TexelCopyBufferInfo {
                    buffer: &up.buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: scale_bytes + c.offset,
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
        self.chroma[slot] = up.chroma.is_some();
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

    /// Bytes of GPU memory each uploaded term slot's maps take: a byte a
    /// texel for luma, two a texel of the chroma surface and view textures
    /// where the slot has chroma, and its records (luma, and chroma where
    /// it has chroma).
    pub fn term_bytes(&self) -> Vec<u64> {
        let l = &self.layout;
        let e = l.element_count as u64;
        let chroma = 2
            * (l.surface_texels()
                + l.view_size().0 as u64 * self.chroma_view_height as u64 * l.view_pages as u64)
            + e * CHROMA_SCALE_BYTES;
        (0..self.terms_ready())
            .map(|k| {
                l.slot_texels() + e * LUMA_SCALE_BYTES + if self.chroma[k] { chroma } else { 0 }
            })
            .collect()
    }

    /// Bytes of GPU memory the model holds (textures and buffers).
    pub fn gpu_bytes(&self) -> u64 {
        self.layout
            .texture_bytes(self.chroma_cap, self.chroma_view_height)
            + self.buffer_bytes
            + self.chroma_scales.size()
    }

    /// Term slots the chroma textures hold.
    pub fn chroma_terms(&self) -> u32 {
        self.chroma_cap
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

fn group_bind(
    device: &wgpu::Device,
    layouts: &Layouts,
    uniform: &wgpu::Buffer,
    luma: &wgpu::Texture,
    chroma: &wgpu::Texture,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("lfm size group"),
        layout: &layouts.group,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&array_view(luma)),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::TextureView(&array_view(chroma)),
            },
        ],
    })
}

fn model_bind(
    device: &wgpu::Device,
    layouts: &Layouts,
    [positions, triangles, elements, view_rows]: &[wgpu::Buffer; 4],
    [scales, chroma_scales]: [&wgpu::Buffer; 2],
    sampler: &wgpu::Sampler,
    view_luma: &wgpu::Texture,
    view_chroma: &wgpu::Texture,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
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
                resource: wgpu::BindingResource::TextureView(&array_view(view_luma)),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: view_rows.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 5,
                resource: wgpu::BindingResource::TextureView(&array_view(view_chroma)),
            },
            wgpu::BindGroupEntry {
                binding: 6,
                resource: scales.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 7,
                resource: chroma_scales.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 8,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
        ],
    })
}

fn scale_buffer(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}
