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

/// What libwayland prints when a Vulkan layer probes for a Wayland display
/// on a machine without one (Mesa's device-select layer does, on every
/// adapter enumeration of an instance with the Wayland surface extension).
/// It is not an error of ours, and rendering goes on correctly.
const WAYLAND_NOISE: &str = "XDG_RUNTIME_DIR is invalid or not set in the environment";

/// Runs `f` (instance creation, adapter enumeration) with stderr caught,
/// then writes back everything it caught except libwayland's complaint
/// about a missing Wayland session, which reads as a failure but is none.
#[cfg(target_os = "linux")]
pub fn without_display_probe_noise<T>(f: impl FnOnce() -> T) -> T {
    use std::io::{Read, Seek, Write};
    use std::os::fd::AsFd;
    /// Puts the saved stderr back, also if `f` panics.
    struct Restore(std::os::fd::OwnedFd);
    impl Drop for Restore {
        fn drop(&mut self) {
            let _ = rustix::stdio::dup2_stderr(&self.0);
        }
    }
    // One at a time: two overlapping redirections would restore each
    // other's sinks and lose stderr for good.
    static ONE: Mutex<()> = Mutex::new(());
    let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
    let (Ok(saved), Ok(mut sink)) = (
        rustix::io::dup(std::io::stderr().as_fd()),
        tempfile::tempfile(),
    ) else {
        return f();
    };
    if rustix::stdio::dup2_stderr(&sink).is_err() {
        return f();
    }
    let out = {
        let _restore = Restore(saved);
        f()
    };
    let mut caught = String::new();
    if sink.rewind().is_ok() && sink.read_to_string(&mut caught).is_ok() {
        let mut err = std::io::stderr().lock();
        for line in caught.lines().filter(|l| !l.contains(WAYLAND_NOISE)) {
            let _ = writeln!(err, "{line}");
        }
    }
    out
}

/// Elsewhere there is no such probe: `f` runs as it is.
#[cfg(not(target_os = "linux"))]
pub fn without_display_probe_noise<T>(f: impl FnOnce() -> T) -> T {
    f()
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
        without_display_probe_noise(|| {
            let instance = wgpu::Instance::new(
                wgpu::InstanceDescriptor::new_without_display_handle_from_env(),
            );
            Self::open(instance, None, allow)
        })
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
        // Exact f32 sums where the device blends them; the renderer falls
        // back to f16 otherwise. (The maps are 8-bit, filterable everywhere.)
        for f in [wgpu::Features::FLOAT32_BLENDABLE] {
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
