//! Bind-group layouts (once per device) and pipelines (once per output
//! format). Nothing here changes while a model loads.

use super::shaders;

/// The bind-group layouts the model and the renderer share.
#[derive(Debug, Clone)]
pub struct Layouts {
    /// Group 0: the frame uniform.
    pub frame: wgpu::BindGroupLayout,
    /// Group 1: positions, triangles, elements, view maps.
    pub model: wgpu::BindGroupLayout,
    /// Group 2: one size group's uniform and surface maps.
    pub group: wgpu::BindGroupLayout,
    /// Resolve group 1: the accumulated sum.
    pub resolve: wgpu::BindGroupLayout,
}

fn uniform(binding: u32, vis: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: vis,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn storage(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn texture(binding: u32, dim: wgpu::TextureViewDimension) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            // Every texture is read with textureLoad: the maps' taps are the
            // spec's, computed in the shader.
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: dim,
            multisampled: false,
        },
        count: None,
    }
}

impl Layouts {
    /// Creates the layouts.
    pub fn new(device: &wgpu::Device) -> Layouts {
        let bgl = |label: &str, entries: &[wgpu::BindGroupLayoutEntry]| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries,
            })
        };
        use wgpu::TextureViewDimension as D;
        Layouts {
            frame: bgl(
                "lfm frame",
                &[uniform(0, wgpu::ShaderStages::VERTEX_FRAGMENT)],
            ),
            model: bgl(
                "lfm model",
                &[
                    storage(0),
                    storage(1),
                    storage(2),
                    texture(3, D::D2Array),
                    storage(4),
                    texture(5, D::D2Array),
                    storage(6),
                    storage(7),
                    wgpu::BindGroupLayoutEntry {
                        binding: 8,
                        visibility: wgpu::ShaderStages::FRAGMENT,
                        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::NonFiltering),
                        count: None,
                    },
                ],
            ),
            group: bgl(
                "lfm size group",
                &[
                    uniform(0, wgpu::ShaderStages::FRAGMENT),
                    texture(1, D::D2Array),
                    texture(2, D::D2Array),
                ],
            ),
            resolve: bgl("lfm resolve", &[texture(0, D::D2)]),
        }
    }
}

/// Depth format of the pre-pass.
pub const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The pipelines for one accumulation format and one output format.
#[derive(Debug, Clone)]
pub struct Pipelines {
    /// Depth pre-pass (writes depth and coverage).
    pub depth: wgpu::RenderPipeline,
    /// One term of one group, added into the accumulation target.
    pub term: wgpu::RenderPipeline,
    /// Accumulated sum to the output.
    pub resolve: wgpu::RenderPipeline,
    /// The direct path's pre-pass: depth only (colour writes masked).
    pub depth_only: wgpu::RenderPipeline,
    /// The direct path before term 1: the coarse level (or the
    /// background) straight to the output, depth written.
    pub coarse_direct: wgpu::RenderPipeline,
    /// The direct path: every term of a group in one draw, converted and
    /// written to the output.
    pub term_direct: wgpu::RenderPipeline,
}

impl Pipelines {
    /// Builds the pipelines.
    pub fn new(
        device: &wgpu::Device,
        layouts: &Layouts,
        accumulation: wgpu::TextureFormat,
        output: wgpu::TextureFormat,
    ) -> Pipelines {
        let lf = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("light_field.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shaders::LIGHT_FIELD.into()),
        });
        let rs = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("resolve.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shaders::RESOLVE.into()),
        });
        let main_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lfm light field"),
            bind_group_layouts: &[
                Some(&layouts.frame),
                Some(&layouts.model),
                Some(&layouts.group),
            ],
            immediate_size: 0,
        });
        let resolve_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lfm resolve"),
            bind_group_layouts: &[Some(&layouts.frame), Some(&layouts.resolve)],
            immediate_size: 0,
        });
        let light_field = |label: &str,
                           fs: &str,
                           target: wgpu::ColorTargetState,
                           write: bool,
                           compare: wgpu::CompareFunction| {
            let targets = [Some(target)];
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&main_layout),
                vertex: wgpu::VertexState {
                    module: &lf,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    // Both faces: open meshes show their inside, as the CPU ray caster does.
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH,
                    depth_write_enabled: Some(write),
                    depth_compare: Some(compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &lf,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let add = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        };
        // Colour targets: written whole, blended by adding, or (the
        // depth-only pre-pass, which must still match its pass's target)
        // not written at all.
        let write = |format| wgpu::ColorTargetState {
            format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        };
        let depth = light_field(
            "lfm depth pre-pass",
            "fs_depth",
            write(accumulation),
            true,
            wgpu::CompareFunction::Less,
        );
        let term = light_field(
            "lfm term pass",
            "fs_term",
            wgpu::ColorTargetState {
                blend: Some(wgpu::BlendState {
                    color: add,
                    alpha: add,
                }),
                ..write(accumulation)
            },
            false,
            wgpu::CompareFunction::Equal,
        );
        // The direct path: no accumulation target, no resolve.
        let depth_only = light_field(
            "lfm depth-only pre-pass",
            "fs_depth_only",
            wgpu::ColorTargetState {
                write_mask: wgpu::ColorWrites::empty(),
                ..write(output)
            },
            true,
            wgpu::CompareFunction::Less,
        );
        let coarse_direct = light_field(
            "lfm coarse level, direct",
            "fs_coarse_direct",
            write(output),
            true,
            wgpu::CompareFunction::Less,
        );
        let term_direct = light_field(
            "lfm terms, direct",
            "fs_term_direct",
            write(output),
            false,
            wgpu::CompareFunction::Equal,
        );
        let resolve = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("lfm resolve"),
            layout: Some(&resolve_layout),
            vertex: wgpu::VertexState {
                module: &rs,
                entry_point: Some("vs_fullscreen"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &rs,
                entry_point: Some("fs_resolve"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: output,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        Pipelines {
            depth,
            term,
            resolve,
            depth_only,
            coarse_direct,
            term_direct,
        }
    }
}
