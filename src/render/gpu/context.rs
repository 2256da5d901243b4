//! Instance, adapter, device and queue, with the checks that turn a GPU
//! that cannot run the renderer into a message instead of a panic.

use super::GpuError;
use std::sync::{Arc, Mutex};

/// A device ready for the renderer.
#[derive(Debug, Clone)]
pub struct Context {
    /// The instance.
    pub instance: wgpu::Instance,
    /// The adapter.
    pub adapter: wgpu::Adapter,
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Device errors nobody scoped, kept instead of panicking.
    errors: Arc<Mutex<Vec<String>>>,
}

/// What the renderer needs beyond WebGPU's defaults: storage buffers read
/// by the vertex stage (not on every GL driver).
fn check(adapter: &wgpu::Adapter) -> Result<(), GpuError> {
    let info = adapter.get_info();
    let down = adapter.get_downlevel_capabilities();
    if !down.flags.contains(wgpu::DownlevelFlags::VERTEX_STORAGE)
        || adapter.limits().max_storage_buffers_per_shader_stage < 3
    {
        return Err(GpuError::Unsupported(format!(
            "{} ({:?}) cannot read storage buffers in vertex shaders; lfm needs Vulkan, Metal or DX12",
            info.name, info.backend
        )));
    }
    Ok(())
}

impl Context {
    /// A context with no surface (for `lfm render` and tests).
    pub fn headless() -> Result<Context, GpuError> {
        Self::headless_with(wgpu::Features::all())
    }

    /// A headless context using at most the optional features in `allow`
    /// (tests use it to run the fallbacks a device without float32
    /// blending or filtering takes).
    pub fn headless_with(allow: wgpu::Features) -> Result<Context, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        Self::open(instance, None, allow)
    }

    /// A context on `instance` whose adapter can present to `surface`.
    pub fn with_instance(
        instance: wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<Context, GpuError> {
        Self::open(instance, surface, wgpu::Features::all())
    }

    fn open(
        instance: wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
        allow: wgpu::Features,
    ) -> Result<Context, GpuError> {
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: surface,
            ..Default::default()
        }))
        .map_err(|e| {
            GpuError::Unsupported(format!(
                "no GPU adapter ({e}); on a machine without a GPU install Mesa's lavapipe (apt install mesa-vulkan-drivers libvulkan1)"
            ))
        })?;
        check(&adapter)?;
        let mut features = wgpu::Features::empty();
        // Exact f32 sums and f32 maps where the device blends and filters
        // them; the renderer falls back to f16 otherwise.
        for f in [
            wgpu::Features::FLOAT32_BLENDABLE,
            wgpu::Features::FLOAT32_FILTERABLE,
        ] {
            if adapter.features().contains(f) && allow.contains(f) {
                features |= f;
            }
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("lfm"),
            required_features: features,
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(format!("requesting a device: {e}")))?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        Ok(Context {
            instance,
            adapter,
            device,
            queue,
            errors,
        })
    }

    /// One line naming the adapter and backend.
    pub fn describe(&self) -> String {
        let i = self.adapter.get_info();
        format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
    }

    /// The first device error nobody scoped since the last call, if any.
    pub fn take_error(&self) -> Option<String> {
        let mut v = self.errors.lock().ok()?;
        let first = v.first().cloned();
        v.clear();
        first
    }
}
