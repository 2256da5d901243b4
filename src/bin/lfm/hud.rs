//! The viewer's heads-up display: a few lines of text in a panel at the
//! window's top-left, drawn from an 8×8 bitmap font (font8x8, public-domain
//! glyphs) rasterised on the CPU into one small texture whenever the text
//! changes, then copied onto the frame pixel for pixel. A UI toolkit would
//! bring a text stack (font parsing, shaping, rasterisation) that made up a
//! fifth of a release build's compile time for a dozen lines of text.
//! The same pipeline lays a capture photo over the render (`draw_photo`),
//! scaled by nearest texel, for comparing the two.

use font8x8::UnicodeFonts;

/// Panel and text colours (sRGB): the panel dark, the text light, errors red.
const PANEL: [u8; 4] = [24, 24, 24, 255];
/// Ordinary lines.
pub(crate) const TEXT: [u8; 3] = [225, 225, 225];
/// An error line.
pub(crate) const ERROR: [u8; 3] = [255, 110, 90];
/// Pixels between the panel and the window's corner, and inside the panel, at scale 1.
const MARGIN: u32 = 8;
const PADDING: u32 = 6;
/// A glyph's cell: 8 pixels, and 3 between lines, at scale 1.
const GLYPH: u32 = 8;
const LEADING: u32 = 3;

const SHADER: &str = r"
struct Place { ndc_min: vec2f, ndc_max: vec2f, origin: vec2f, texels_per_pixel: vec2f };
@group(0) @binding(0) var<uniform> place: Place;
@group(0) @binding(1) var panel: texture_2d<f32>;

struct Out { @builtin(position) pos: vec4f };

@vertex fn vs(@builtin(vertex_index) i: u32) -> Out {
    let c = vec2f(f32(i & 1u), f32(i >> 1u));
    var o: Out;
    o.pos = vec4f(mix(place.ndc_min, place.ndc_max, c), 0.0, 1.0);
    return o;
}

@fragment fn fs(v: Out) -> @location(0) vec4f {
    let p = vec2i(floor((v.pos.xy - place.origin) * place.texels_per_pixel));
    return textureLoad(panel, p, 0);
}
";

/// The panel's texture, the text it shows and its size in pixels.
struct Panel {
    lines: Vec<(String, [u8; 3])>,
    scale: u32,
    size: (u32, u32),
    bind_group: wgpu::BindGroup,
}

/// A photo's texture, by the file it came from.
struct Photo {
    key: std::path::PathBuf,
    size: (u32, u32),
    bind_group: wgpu::BindGroup,
}

pub(crate) struct Hud {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    place: wgpu::Buffer,
    panel: Option<Panel>,
    photo_place: wgpu::Buffer,
    photo: Option<Photo>,
}

impl Hud {
    pub(crate) fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Hud {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("lfm hud"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lfm hud"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lfm hud"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("lfm hud"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleStrip,
                ..Default::default()
            },
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let place = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("lfm hud place"),
            size: 32,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let photo_place = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("lfm photo place"),
            size: 32,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Hud {
            pipeline,
            layout,
            place,
            panel: None,
            photo_place,
            photo: None,
        }
    }

    /// Draws photo `key` (sRGB `rgba`, `photo` pixels) over `view` (`size`
    /// pixels) from its top-left corner at `scale` window pixels per photo
    /// pixel, its left `share` only (the rest shows the render beneath).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn draw_photo(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        size: (u32, u32),
        key: &std::path::Path,
        rgba: &[u8],
        photo: (u32, u32),
        scale: f32,
        share: f32,
    ) {
        if self.photo.as_ref().is_none_or(|p| p.key != key) {
            let bind_group = self.bind(device, queue, rgba, photo, &self.photo_place);
            self.photo = Some(Photo {
                key: key.to_path_buf(),
                size: photo,
                bind_group,
            });
        }
        let Some(p) = &self.photo else { return };
        let (w, h) = (size.0.max(1) as f32, size.1.max(1) as f32);
        let ndc = |x: f32, y: f32| [2.0 * x / w - 1.0, 1.0 - 2.0 * y / h];
        let (pw, ph) = (p.size.0 as f32 * scale, p.size.1 as f32 * scale);
        let (a, b) = (ndc(0.0, 0.0), ndc(pw * share.clamp(0.0, 1.0), ph));
        let inv = 1.0 / scale.max(1e-6);
        let place: [f32; 8] = [a[0], a[1], b[0], b[1], 0.0, 0.0, inv, inv];
        let bytes: Vec<u8> = place.iter().flat_map(|f| f.to_le_bytes()).collect();
        queue.write_buffer(&self.photo_place, 0, &bytes);
        self.quad(encoder, view, &p.bind_group);
    }

    /// Draws `lines` over `view` (`size` pixels), at `scale` pixels per font pixel.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn draw(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        size: (u32, u32),
        scale: u32,
        lines: Vec<(String, [u8; 3])>,
    ) {
        let scale = scale.max(1);
        if self
            .panel
            .as_ref()
            .is_none_or(|p| p.lines != lines || p.scale != scale)
        {
            self.panel = Some(self.make_panel(device, queue, lines, scale));
        }
        let Some(panel) = &self.panel else { return };
        let (w, h) = (size.0.max(1) as f32, size.1.max(1) as f32);
        let o = (MARGIN * scale) as f32;
        let (pw, ph) = (panel.size.0 as f32, panel.size.1 as f32);
        let ndc = |x: f32, y: f32| [2.0 * x / w - 1.0, 1.0 - 2.0 * y / h];
        let (a, b) = (ndc(o, o), ndc(o + pw, o + ph));
        let place: [f32; 8] = [a[0], a[1], b[0], b[1], o, o, 1.0, 1.0];
        let bytes: Vec<u8> = place.iter().flat_map(|f| f.to_le_bytes()).collect();
        queue.write_buffer(&self.place, 0, &bytes);
        self.quad(encoder, view, &panel.bind_group);
    }

    /// One pass over `view` (kept, not cleared) drawing `bind_group`'s texture at its place.
    fn quad(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        bind_group: &wgpu::BindGroup,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("lfm hud"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bind_group, &[]);
        pass.draw(0..4, 0..1);
    }

    fn make_panel(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        lines: Vec<(String, [u8; 3])>,
        scale: u32,
    ) -> Panel {
        let (pixels, size) = rasterise(&lines, scale);
        let bind_group = self.bind(device, queue, &pixels, size, &self.place);
        Panel {
            lines,
            scale,
            size,
            bind_group,
        }
    }
}

impl Hud {
    /// An sRGB texture of `pixels` (`size`), bound with the `place` uniform.
    fn bind(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        pixels: &[u8],
        size: (u32, u32),
        place: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("lfm hud"),
            size: wgpu::Extent3d {
                width: size.0.max(1),
                height: size.1.max(1),
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        queue.write_texture(
            texture.as_image_copy(),
            pixels,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * size.0.max(1)),
                rows_per_image: None,
            },
            texture.size(),
        );
        let tv = texture.create_view(&Default::default());
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("lfm hud"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: place.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&tv),
                },
            ],
        })
    }
}

/// The glyph of `c`: ASCII, then Latin-1 (the `·` of the help line); a
/// character the font lacks is left blank.
fn glyph(c: char) -> [u8; 8] {
    font8x8::BASIC_FONTS
        .get(c)
        .or_else(|| font8x8::LATIN_FONTS.get(c))
        .unwrap_or([0; 8])
}

/// The panel's RGBA8 pixels (row-major) and size: the panel colour, each
/// line's glyphs in its colour, `scale` pixels per font pixel.
fn rasterise(lines: &[(String, [u8; 3])], scale: u32) -> (Vec<u8>, (u32, u32)) {
    let cols = lines
        .iter()
        .map(|(l, _)| l.chars().count() as u32)
        .max()
        .unwrap_or(0);
    let pad = PADDING * scale;
    let line_h = (GLYPH + LEADING) * scale;
    let w = 2 * pad + cols * GLYPH * scale;
    let h = 2 * pad + (lines.len() as u32 * line_h).saturating_sub(LEADING * scale);
    let (w, h) = (w.max(1), h.max(1));
    let mut px: Vec<u8> = PANEL.repeat((w * h) as usize);
    for (row, (text, colour)) in lines.iter().enumerate() {
        let top = pad + row as u32 * line_h;
        for (col, c) in text.chars().enumerate() {
            let left = pad + col as u32 * GLYPH * scale;
            for (gy, bits) in glyph(c).iter().enumerate() {
                for gx in 0..GLYPH {
                    if bits >> gx & 1 == 0 {
                        continue;
                    }
                    for sy in 0..scale {
                        for sx in 0..scale {
                            let x = left + gx * scale + sx;
                            let y = top + gy as u32 * scale + sy;
                            let i = 4 * (y * w + x) as usize;
                            px[i..i + 3].copy_from_slice(colour);
                        }
                    }
                }
            }
        }
    }
    (px, (w, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An "I" is one solid bar in the font: the rasterised panel has the
    /// text colour exactly where the glyph's bits say, the panel elsewhere.
    #[test]
    fn glyph_bits_land_where_the_font_says() {
        let lines = vec![("I".to_string(), TEXT)];
        for scale in [1, 2] {
            let (px, (w, h)) = rasterise(&lines, scale);
            assert_eq!(
                (w, h),
                (
                    2 * PADDING * scale + 8 * scale,
                    2 * PADDING * scale + 8 * scale
                )
            );
            let bits = glyph('I');
            let mut lit = 0;
            for y in 0..h {
                for x in 0..w {
                    let i = 4 * (y * w + x) as usize;
                    let (gx, gy) = (
                        (x as i64 - (PADDING * scale) as i64).div_euclid(scale as i64),
                        (y as i64 - (PADDING * scale) as i64).div_euclid(scale as i64),
                    );
                    let on = (0..8).contains(&gx)
                        && (0..8).contains(&gy)
                        && bits[gy as usize] >> gx & 1 == 1;
                    let want: &[u8] = if on { &TEXT } else { &PANEL[..3] };
                    assert_eq!(&px[i..i + 3], want, "scale {scale} at ({x}, {y})");
                    lit += on as u32;
                }
            }
            let set: u32 = bits.iter().map(|b| b.count_ones()).sum();
            assert!(set > 10);
            assert_eq!(lit, set * scale * scale);
        }
    }
}
