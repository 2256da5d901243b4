//! The renderer: draws a [`GpuModel`] from a camera into a given texture
//! view, so the window and `lfm render` share every line of it.
//!
//! The paper's frame: a render pass clearing the accumulation target and
//! depth, the depth pre-pass over all triangles, then the texture-sorted
//! loop: for each size group (its surface maps bound once), for each term,
//! Eq. 8's term added into the float target with depth compare Equal; a
//! second pass resolves the sum to linear RGB into the output view. A draw
//! adds `batch` terms from its instance index on (1 is the paper's one
//! pass per term).
//!
//! By default one draw per group adds every term, so each pixel is written
//! once, by its visible triangle, with the sum held in f32 registers: that
//! frame needs neither the float target nor the resolve, and draws in one
//! pass straight into the output view (a depth-only pre-pass, then each
//! group's draw converting its sum to linear RGB). Both ways are checked
//! against the CPU reference renderer and timed by `lfm bench render`.

use super::layout::FrameUniform;
use super::model::GpuModel;
use super::pipelines::{DEPTH, Layouts, Pipelines};
use crate::model::Camera;
use glam::{DMat4, DVec4};
use wgpu::util::DeviceExt;

/// What the output view receives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Output {
    /// A float target: linear RGB, alpha = coverage (0 where no surface).
    Float,
    /// A display (an sRGB view): clamped linear RGB over this linear
    /// background colour; the background alone until a term is drawn.
    Display([f32; 4]),
}

/// The float target the paper's additive passes sum into, and the
/// resolve's binding of it.
struct Accumulation {
    view: wgpu::TextureView,
    resolve_bind: wgpu::BindGroup,
}

/// Size-dependent targets.
struct Targets {
    size: (u32, u32),
    depth: wgpu::TextureView,
    /// Made on the first frame drawn through it: the default (direct)
    /// frame never needs it.
    accumulation: Option<Accumulation>,
}

/// Pipelines and targets; the model is passed per frame.
pub struct Renderer {
    layouts: Layouts,
    pipelines: Pipelines,
    accumulation: wgpu::TextureFormat,
    frame: wgpu::Buffer,
    frame_bind: wgpu::BindGroup,
    targets: Option<Targets>,
    output: Output,
    batch: u32,
}

/// Terms per draw unless set: every term of a group in one draw. The
/// group-sorted order stays (each group's maps bound once); within a draw
/// the fragment loops over the terms, computing its taps once. One pass per
/// term, the paper's loop for GPUs without loops, is `set_terms_per_draw(1)`.
pub const DEFAULT_BATCH: u32 = u32::MAX;

/// The accumulation format: RGBA32F where the device can blend it (exact
/// sums, as the CPU's f32), else RGBA16F.
pub fn accumulation_format(device: &wgpu::Device) -> wgpu::TextureFormat {
    if device
        .features()
        .contains(wgpu::Features::FLOAT32_BLENDABLE)
    {
        wgpu::TextureFormat::Rgba32Float
    } else {
        wgpu::TextureFormat::Rgba16Float
    }
}

/// World to clip space for a pinhole camera (+x right, +y down, +z forward,
/// pixel centres at half-integers): clip x, y follow the pixel grid, depth
/// maps [near, far] to [0, 1].
pub fn clip_from_world(cam: &Camera, near: f64, far: f64) -> DMat4 {
    let (w, h) = (cam.width as f64, cam.height as f64);
    let a = far / (far - near);
    let b = -far * near / (far - near);
    // Rows act on camera-space (x, y, z, 1).
    let proj = DMat4::from_cols(
        DVec4::new(2.0 * cam.fx / w, 0.0, 0.0, 0.0),
        DVec4::new(0.0, -2.0 * cam.fy / h, 0.0, 0.0),
        DVec4::new(2.0 * cam.cx / w - 1.0, 1.0 - 2.0 * cam.cy / h, a, 1.0),
        DVec4::new(0.0, 0.0, b, 0.0),
    );
    let r = cam.rotation;
    let t = cam.translation;
    let view = DMat4::from_cols(
        r.x_axis.extend(0.0),
        r.y_axis.extend(0.0),
        r.z_axis.extend(0.0),
        t.extend(1.0),
    );
    proj * view
}

/// Near and far planes that enclose a bounding sphere seen from `eye`.
pub fn depth_range(eye: glam::DVec3, centre: glam::DVec3, radius: f64) -> (f64, f64) {
    let d = (eye - centre).length();
    let far = (d + radius) * 1.01 + 1e-6;
    let near = ((d - radius) * 0.99).max(far * 1e-5);
    (near, far)
}

impl Renderer {
    /// A renderer writing `output` into views of format `format`.
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, output: Output) -> Renderer {
        let layouts = Layouts::new(device);
        let accumulation = accumulation_format(device);
        let pipelines = Pipelines::new(device, &layouts, accumulation, format);
        let frame = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("lfm frame"),
            contents: bytemuck::bytes_of(&FrameUniform::zeroed()),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let frame_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("lfm frame"),
            layout: &layouts.frame,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: frame.as_entire_binding(),
            }],
        });
        Renderer {
            layouts,
            pipelines,
            accumulation,
            frame,
            frame_bind,
            targets: None,
            output,
            batch: DEFAULT_BATCH,
        }
    }

    /// The bind-group layouts a [`GpuModel`] must be built with.
    pub fn layouts(&self) -> &Layouts {
        &self.layouts
    }

    /// The accumulation target's format.
    pub fn accumulation(&self) -> wgpu::TextureFormat {
        self.accumulation
    }

    /// Terms one draw adds: 1 is the paper's loop (one additive pass per
    /// group and term); more computes each fragment's taps once for that
    /// many terms (the same sum, fewer passes).
    pub fn set_terms_per_draw(&mut self, batch: u32) {
        self.batch = batch.max(1);
    }

    /// Sets the display background.
    pub fn set_output(&mut self, output: Output) {
        self.output = output;
    }

    /// The depth target at `size`, and the float target too when
    /// `accumulate` (each remade only when the size changes).
    fn ensure_targets(&mut self, device: &wgpu::Device, size: (u32, u32), accumulate: bool) {
        let size = (size.0.max(1), size.1.max(1));
        let tex = |label: &str, format: wgpu::TextureFormat| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d {
                        width: size.0,
                        height: size.1,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                        | wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        };
        if self.targets.as_ref().is_none_or(|t| t.size != size) {
            self.targets = Some(Targets {
                size,
                depth: tex("lfm depth", DEPTH),
                accumulation: None,
            });
        }
        let targets = self.targets.as_mut().expect("made above");
        if accumulate && targets.accumulation.is_none() {
            let view = tex("lfm accumulation", self.accumulation);
            let resolve_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("lfm resolve"),
                layout: &self.layouts.resolve,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&view),
                }],
            });
            targets.accumulation = Some(Accumulation { view, resolve_bind });
        }
    }

    /// Records a frame of `model` seen by `cam` with its first `terms` terms
    /// (at most those uploaded) into `view`, which must be `cam.width ×
    /// cam.height`. `bounds` is the model's bounding sphere (centre,
    /// radius), for the depth range.
    #[allow(clippy::too_many_arguments)]
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        model: Option<&GpuModel>,
        cam: &Camera,
        bounds: (glam::DVec3, f64),
        terms: usize,
        view: &wgpu::TextureView,
    ) {
        let terms = model.map_or(0, |m| terms.min(m.terms_ready()));
        let eye = cam.center();
        let (near, far) = depth_range(eye, bounds.0, bounds.1);
        let l = model.map(|m| m.layout());
        let (mode, background) = match self.output {
            Output::Float => (0, [0.0; 4]),
            Output::Display(bg) => (1, bg),
        };
        let uniform = FrameUniform {
            clip_from_world: clip_from_world(cam, near, far).as_mat4().to_cols_array_2d(),
            eye: eye.as_vec3().extend(1.0).to_array(),
            background,
            layers: l.map_or(1, |l| l.layers),
            view_res: l.map_or(1, |l| l.view_res),
            colour: model.map_or(0, |m| m.colour()),
            mode,
            terms: terms as u32,
            batch: self.batch,
            chroma_terms: model.map_or(0, |m| m.chroma_terms()),
            view_pages: l.map_or(1, |l| l.view_pages),
            elements: l.map_or(0, |l| l.element_count),
            _pad: [0; 3],
        };
        queue.write_buffer(&self.frame, 0, bytemuck::bytes_of(&uniform));
        let batch = self.batch.max(1) as usize;
        let direct = terms == 0 || batch >= terms;
        self.ensure_targets(device, (cam.width, cam.height), !direct);
        if direct {
            self.render_direct(encoder, model, terms, view);
            return;
        }
        let targets = self.targets.as_ref().expect("ensured above");
        let acc = targets.accumulation.as_ref().expect("ensured above");
        let (frame_bind, pipes) = (&self.frame_bind, &self.pipelines);
        {
            let mut pass = light_field_pass(
                encoder,
                "lfm light field",
                &acc.view,
                wgpu::Color::TRANSPARENT,
                &targets.depth,
            );
            if let Some(m) = model {
                pass.set_bind_group(0, frame_bind, &[]);
                pass.set_bind_group(1, m.model_bind(), &[]);
                pass.set_pipeline(&pipes.depth);
                draw_groups(&mut pass, m, &[0]);
                pass.set_pipeline(&pipes.term);
                let firsts: Vec<u32> = (0..terms as u32).step_by(batch).collect();
                draw_groups(&mut pass, m, &firsts);
            }
        }
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("lfm resolve"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&pipes.resolve);
        pass.set_bind_group(0, frame_bind, &[]);
        pass.set_bind_group(1, &acc.resolve_bind, &[]);
        pass.draw(0..3, 0..1);
    }

    /// One draw per group adds every term: one pass straight into `view`
    /// (depth-only pre-pass, then each group's terms converted and written
    /// by the pixel's visible triangle), no accumulation target or resolve.
    /// Before term 1 the coarse level (or the background) is drawn instead.
    fn render_direct(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        model: Option<&GpuModel>,
        terms: usize,
        view: &wgpu::TextureView,
    ) {
        let clear = match self.output {
            Output::Float => wgpu::Color::TRANSPARENT,
            Output::Display(bg) => wgpu::Color {
                r: bg[0] as f64,
                g: bg[1] as f64,
                b: bg[2] as f64,
                a: bg[3] as f64,
            },
        };
        let depth = &self.targets.as_ref().expect("ensured by render").depth;
        let mut pass = light_field_pass(encoder, "lfm light field, direct", view, clear, depth);
        let Some(m) = model else {
            return;
        };
        let pipes = &self.pipelines;
        pass.set_bind_group(0, &self.frame_bind, &[]);
        pass.set_bind_group(1, m.model_bind(), &[]);
        let passes: &[&wgpu::RenderPipeline] = if terms == 0 {
            &[&pipes.coarse_direct]
        } else {
            &[&pipes.depth_only, &pipes.term_direct]
        };
        for pipeline in passes {
            pass.set_pipeline(pipeline);
            draw_groups(&mut pass, m, &[0]);
        }
    }
}

/// A render pass clearing `view` to `clear` and `depth` to the far plane,
/// the depth discarded at the end.
fn light_field_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    clear: wgpu::Color,
    depth: &wgpu::TextureView,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(clear),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: depth,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(1.0),
                store: wgpu::StoreOp::Discard,
            }),
            stencil_ops: None,
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// Each non-empty size group's triangles (its maps bound), one draw per
/// entry of `firsts`, the first term that draw adds (its instance index).
fn draw_groups(pass: &mut wgpu::RenderPass<'_>, m: &GpuModel, firsts: &[u32]) {
    for (g, grp) in m.layout().groups.iter().enumerate() {
        if grp.count == 0 {
            continue;
        }
        pass.set_bind_group(2, m.group_bind(g), &[]);
        for &k in firsts {
            pass.draw(3 * grp.start..3 * (grp.start + grp.count), k..k + 1);
        }
    }
}

use bytemuck::Zeroable;
