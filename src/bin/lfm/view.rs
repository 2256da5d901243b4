//! `lfm view`: a window (winit) on the shared GPU renderer, with an orbit
//! camera and a heads-up display (`hud`). The archive arrives through the
//! progressive feed on other threads; between frames the loop records at
//! most one term's copies, so a frame never waits on decoding.

use anyhow::{Context as _, Result};
use lfm::client::LoadStatus;
use lfm::render::gpu::feed::{self, Update};
use lfm::render::gpu::{Context, GpuModel, Output, Renderer};
use std::sync::Arc;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop, EventLoopProxy};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use crate::hud::{self, Hud};
use crate::orbit::{Opening, Orbit, Up};

/// Prints a progress line; a closed stdout (the reader went away) is not
/// worth stopping the window for.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

#[derive(clap::Args)]
pub struct ViewArgs {
    /// The archive: a file or an http:// URL (HTTP ranges, or the stream with --stream).
    pub archive: String,
    /// Read lfm-serve's progressive stream instead of byte ranges.
    #[arg(long)]
    pub stream: bool,
    /// Bytes per second (the stream's rate=, or a throttle on ranges and files).
    #[arg(long)]
    pub rate: Option<u64>,
    /// Window size WxH.
    #[arg(long, value_parser = super::render_cmd::parse_size, default_value = "960x720")]
    pub size: (u32, u32),
    /// Close the window this many seconds after the last term arrived (for scripts).
    #[arg(long)]
    pub quit_after: Option<f64>,
    /// Save a screenshot once the last term has arrived, as the S key does.
    #[arg(long)]
    pub screenshot: bool,
    /// The capture folder the archive was made from: P lays the photo of
    /// the capture camera nearest the view over the render, with their PSNR.
    #[arg(long)]
    pub capture: Option<std::path::PathBuf>,
    /// With --capture: once the last term has arrived, compare with the
    /// photo nearest the opening view (as P does) and print its PSNR.
    #[arg(long, requires = "capture")]
    pub compare: bool,
}

/// The photo the view is compared with.
struct Compare {
    /// Index into `App::cameras`.
    index: usize,
    /// The photo, sRGB bytes.
    rgba: Vec<u8>,
    size: (u32, u32),
    /// The PSNR against the render and the terms it was measured at.
    psnr: Option<(usize, f64)>,
}

/// Linear background colour: a dark grey that no lit surface is mistaken for.
const BACKGROUND: [f32; 4] = [0.02, 0.025, 0.03, 1.0];

/// What the display shows about the load.
#[derive(Default)]
struct Status {
    declared_terms: usize,
    terms: usize,
    bytes: u64,
    total: u64,
    error: Option<String>,
    note: Option<String>,
    done_at: Option<Instant>,
    first_frame_with_terms: Option<Duration>,
}

struct Gpu {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    view_format: wgpu::TextureFormat,
    ctx: Context,
    renderer: Renderer,
    model: Option<GpuModel>,
    bounds: (glam::DVec3, f64),
    hud: Hud,
}

struct App {
    args: ViewArgs,
    proxy: EventLoopProxy<()>,
    gpu: Option<Gpu>,
    updates: Option<Receiver<Update>>,
    status: Status,
    orbit: Orbit,
    /// Where the orbit opens and R returns to.
    opening: Opening,
    dragging: Option<(f64, f64)>,
    cursor: (f64, f64),
    started: Instant,
    last_frame: Option<Instant>,
    frame_ms: f64,
    /// The frame time the display shows, and when it last took `frame_ms`:
    /// four times a second, so the panel is redrawn at that rate, not per frame.
    shown_frame_ms: f64,
    shown_at: Option<Instant>,
    failure: Option<anyhow::Error>,
    /// A screenshot is wanted with the next frame (S, or `--screenshot`).
    shot: bool,
    /// The orbit has moved since it opened: screenshots are named "view".
    moved: bool,
    /// The capture's cameras (train, then test) and which split each is from.
    cameras: Vec<(lfm::model::Camera, &'static str)>,
    /// Comparing with a photo (P).
    compare: Option<Compare>,
    /// The renderer that measures the PSNR (into a float target).
    measure: Option<Renderer>,
    /// `--compare` has been done, and its PSNR printed.
    compared: bool,
    printed: bool,
}

impl App {
    fn init(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let (w, h) = self.args.size;
        let attrs = Window::default_attributes()
            .with_title(format!("lfm view {}", self.args.archive))
            .with_inner_size(winit::dpi::PhysicalSize::new(w, h));
        let window = Arc::new(el.create_window(attrs).context("opening a window")?);
        let (surface, ctx) = lfm::render::gpu::context::without_display_probe_noise(|| {
            let instance =
                wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(
                    Box::new(el.owned_display_handle()),
                ));
            let surface = instance
                .create_surface(window.clone())
                .context("creating the window's surface")?;
            let ctx = Context::with_instance(instance, Some(&surface))?;
            anyhow::Ok((surface, ctx))
        })?;
        let size = window.inner_size();
        let mut config = surface
            .get_default_config(&ctx.adapter, size.width.max(1), size.height.max(1))
            .context("the window's surface is not supported by this GPU")?;
        // Draw through an sRGB view so the hardware encodes, whatever the surface offers.
        let view_format = config.format.add_srgb_suffix();
        config.view_formats = vec![view_format];
        // Screenshots copy the frame out, where the surface allows it.
        if surface
            .get_capabilities(&ctx.adapter)
            .usages
            .contains(wgpu::TextureUsages::COPY_SRC)
        {
            config.usage |= wgpu::TextureUsages::COPY_SRC;
        }
        surface.configure(&ctx.device, &config);
        let renderer = Renderer::new(&ctx.device, view_format, Output::Display(BACKGROUND));
        let hud = Hud::new(&ctx.device, view_format);
        say!("lfm view: {} on {}", self.args.archive, ctx.describe());
        self.updates = Some(Self::feed(&self.args, &self.proxy, &ctx)?);
        self.gpu = Some(Gpu {
            window,
            surface,
            config,
            view_format,
            ctx,
            renderer,
            model: None,
            bounds: (glam::DVec3::ZERO, 1.0),
            hud,
        });
        Ok(())
    }

    /// The feed of `args.archive` onto `ctx`'s device, waking `proxy`.
    fn feed(
        args: &ViewArgs,
        proxy: &EventLoopProxy<()>,
        ctx: &Context,
    ) -> Result<Receiver<Update>> {
        let source = lfm::client::loader::open(&args.archive, args.stream, args.rate)?;
        let proxy = proxy.clone();
        Ok(feed::spawn(
            source,
            None,
            ctx.device.clone(),
            ctx.device.limits(),
            move || {
                let _ = proxy.send_event(());
            },
        ))
    }

    /// Opens `archive` in place of the one shown (a file dropped on the
    /// window): the old feed is dropped, its thread stops at its next send.
    fn open(&mut self, archive: String) {
        let old = std::mem::replace(&mut self.args.archive, archive);
        let Some(gpu) = self.gpu.as_ref() else {
            return;
        };
        match Self::feed(&self.args, &self.proxy, &gpu.ctx) {
            Ok(rx) => {
                say!("lfm view: {}", self.args.archive);
                self.updates = Some(rx);
                let gpu = self.gpu.as_mut().expect("checked above");
                gpu.model = None;
                self.status = Status::default();
                self.opening = Opening::default();
                self.orbit = Orbit::open(&self.opening, Up::Archive);
                self.moved = false;
                self.started = Instant::now();
                self.title();
            }
            Err(e) => {
                self.status.error = Some(format!("{}: {e:#}", self.args.archive));
                self.args.archive = old;
            }
        }
    }

    /// The window's title: the archive and how much of it has arrived.
    fn title(&self) {
        let Some(gpu) = self.gpu.as_ref() else {
            return;
        };
        let s = &self.status;
        let name = std::path::Path::new(&self.args.archive)
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or(&self.args.archive);
        let progress = if s.error.is_some() {
            " — error".to_string()
        } else if s.declared_terms == 0 {
            " — loading".to_string()
        } else {
            format!(
                " — term {}/{}, {:.1} of {:.1} MB",
                s.terms,
                s.declared_terms,
                s.bytes as f64 / 1e6,
                s.total as f64 / 1e6
            )
        };
        gpu.window.set_title(&format!("lfm view {name}{progress}"));
    }

    /// Applies pending updates: everything but term uploads at once, and at
    /// most one term's copies (recorded into `encoder`) per frame.
    fn drain(&mut self, encoder: &mut wgpu::CommandEncoder) {
        let (Some(rx), Some(gpu)) = (self.updates.as_ref(), self.gpu.as_mut()) else {
            return;
        };
        let mut changed = false;
        while let Ok(u) = rx.try_recv() {
            changed = true;
            match u {
                Update::Head { terms, bytes } => {
                    self.status.declared_terms = terms;
                    self.status.total = bytes;
                }
                Update::Geometry {
                    data,
                    bounds,
                    bytes,
                    up,
                    default_view,
                } => {
                    self.status.bytes = bytes;
                    match GpuModel::new(&gpu.ctx.device, gpu.renderer.layouts(), &data) {
                        Ok(m) => {
                            gpu.model = Some(m);
                            gpu.bounds = bounds;
                            // Opens where the manifest says, upright.
                            self.opening = Opening {
                                up,
                                view: default_view,
                                bounds,
                            };
                            self.orbit = Orbit::open(&self.opening, Up::Archive);
                        }
                        Err(e) => self.status.error = Some(e.to_string()),
                    }
                }
                Update::Term { k, uploads, bytes } => {
                    if let Some(m) = gpu.model.as_mut() {
                        for up in &uploads {
                            if let Err(e) =
                                m.apply(&gpu.ctx.device, gpu.renderer.layouts(), encoder, up)
                            {
                                self.status.error = Some(e.to_string());
                            }
                        }
                    }
                    self.status.terms = k;
                    self.status.bytes = bytes;
                    say!(
                        "term {k}/{} at {:.2} s ({bytes} bytes)",
                        self.status.declared_terms,
                        self.started.elapsed().as_secs_f64()
                    );
                    // One term per frame: the next waits for the next frame.
                    break;
                }
                Update::Status(LoadStatus::Resumed { from, why }) => {
                    self.status.note = Some(format!("resumed at byte {from} ({why})"));
                }
                Update::Status(LoadStatus::Failed(why)) => {
                    say!("error: {why}");
                    self.status.error = Some(why);
                    self.status.done_at.get_or_insert_with(Instant::now);
                }
                Update::Status(LoadStatus::Done { bytes }) => {
                    self.status.bytes = self.status.bytes.max(bytes);
                    self.shot |= self.args.screenshot;
                    say!(
                        "loaded: {} of {} terms, {bytes} bytes",
                        self.status.terms,
                        self.status.declared_terms
                    );
                    self.status.done_at.get_or_insert_with(Instant::now);
                }
            }
        }
        if changed {
            self.title();
        }
    }

    /// The display's lines: the archive, the terms and bytes received, the
    /// frame time, GPU memory, the adapter, any note or error, the keys.
    fn hud_lines(
        &self,
        gpu_bytes: u64,
        term_bytes: &[u64],
        adapter: &str,
    ) -> Vec<(String, [u8; 3])> {
        let s = &self.status;
        let mb = |b: u64| b as f64 / 1e6;
        let mut lines = vec![
            self.args.archive.clone(),
            format!("terms {} / {}", s.terms, s.declared_terms),
            format!("received {:.2} / {:.2} MB", mb(s.bytes), mb(s.total)),
            format!(
                "frame {:.1} ms, {:.0} fps",
                self.shown_frame_ms,
                1e3 / self.shown_frame_ms.max(1e-3)
            ),
            format!(
                "GPU memory {:.1} MB (terms {} MB)",
                mb(gpu_bytes),
                crate::per_term_mb(term_bytes)
            ),
            adapter.to_string(),
        ];
        if let Some(c) = &self.compare {
            let (cam, split) = &self.cameras[c.index];
            lines.push(match c.psnr {
                Some((k, p)) => format!(
                    "photo {} ({split}) left, render right: {p:.2} dB at K = {k}",
                    cam.name
                ),
                None => format!("photo {} ({split}) left, render right", cam.name),
            });
            lines.push(", . other photos   P back".into());
        }
        lines.extend(s.note.clone());
        let mut out: Vec<(String, [u8; 3])> = lines.into_iter().map(|l| (l, hud::TEXT)).collect();
        if let Some(e) = &s.error {
            out.push((format!("error: {e}"), hud::ERROR));
        }
        let photo = if self.cameras.is_empty() {
            ""
        } else {
            " · P: photo"
        };
        out.push((
            format!("drag: orbit · wheel: zoom · R: reset · U: up axis · S: screenshot{photo} · Esc: quit"),
            hud::TEXT,
        ));
        out
    }

    fn frame(&mut self) -> Result<()> {
        let Some(gpu) = self.gpu.as_ref() else {
            return Ok(());
        };
        let mut encoder = gpu.ctx.device.create_command_encoder(&Default::default());
        self.drain(&mut encoder);
        let Some(gpu) = self.gpu.as_mut() else {
            return Ok(());
        };
        let frame = match gpu.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f)
            | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                gpu.surface.configure(&gpu.ctx.device, &gpu.config);
                gpu.ctx.queue.submit([encoder.finish()]);
                return Ok(());
            }
            _ => {
                gpu.ctx.queue.submit([encoder.finish()]);
                return Ok(());
            }
        };
        let view = frame.texture.create_view(&wgpu::TextureViewDescriptor {
            format: Some(gpu.view_format),
            ..Default::default()
        });
        let size = (gpu.config.width, gpu.config.height);
        // Comparing: the photo's camera, fitted to the window from its top-left.
        let fit = self.compare.as_ref().map(|c| {
            let cam = &self.cameras[c.index].0;
            let s = (size.0 as f64 / cam.width as f64).min(size.1 as f64 / cam.height as f64);
            let mut fitted = cam.clone();
            fitted.width = size.0;
            fitted.height = size.1;
            fitted.fx *= s;
            fitted.fy *= s;
            fitted.cx *= s;
            fitted.cy *= s;
            (fitted, s)
        });
        let cam = fit
            .as_ref()
            .map_or_else(|| self.orbit.camera(size), |f| f.0.clone());
        gpu.renderer.render(
            &gpu.ctx.device,
            &gpu.ctx.queue,
            &mut encoder,
            gpu.model.as_ref(),
            &cam,
            gpu.bounds,
            usize::MAX,
            &view,
        );
        if self.status.terms > 0 && self.status.first_frame_with_terms.is_none() {
            self.status.first_frame_with_terms = Some(self.started.elapsed());
        }
        if self.shot {
            // The picture alone, without the display.
            self.shot = false;
            gpu.ctx.queue.submit([encoder.finish()]);
            let name = self.screenshot_name();
            let gpu = self.gpu.as_ref().expect("checked above");
            match screenshot(gpu, &frame.texture, &name) {
                Ok(()) => say!("screenshot: {}", name.display()),
                Err(e) => self.status.error = Some(format!("screenshot: {e}")),
            }
            let gpu = self.gpu.as_mut().expect("checked above");
            gpu.window.pre_present_notify();
            gpu.ctx.queue.present(frame);
            return Ok(());
        }
        if let (Some(c), Some((_, scale))) = (&self.compare, &fit) {
            let path = &self.cameras[c.index].0.image_path;
            gpu.hud.draw_photo(
                &gpu.ctx.device,
                &gpu.ctx.queue,
                &mut encoder,
                &view,
                size,
                path,
                &c.rgba,
                c.size,
                *scale as f32,
                0.5,
            );
        }
        // The display.
        let gpu_bytes =
            gpu.model.as_ref().map_or(0, |m| m.gpu_bytes()) + size.0 as u64 * size.1 as u64 * 24;
        let adapter = gpu.ctx.describe();
        let term_bytes = gpu
            .model
            .as_ref()
            .map(|m| m.term_bytes())
            .unwrap_or_default();
        let lines = self.hud_lines(gpu_bytes, &term_bytes, &adapter);
        let gpu = self.gpu.as_mut().expect("checked above");
        let scale = gpu.window.scale_factor().round().max(1.0) as u32;
        gpu.hud.draw(
            &gpu.ctx.device,
            &gpu.ctx.queue,
            &mut encoder,
            &view,
            size,
            scale,
            lines,
        );
        gpu.ctx.queue.submit([encoder.finish()]);
        gpu.window.pre_present_notify();
        gpu.ctx.queue.present(frame);
        if let Some(e) = gpu.ctx.take_error() {
            self.status.error = Some(e);
        }
        let now = Instant::now();
        if let Some(last) = self.last_frame {
            let ms = (now - last).as_secs_f64() * 1e3;
            // Smoothed, so the display is readable.
            self.frame_ms = if self.frame_ms == 0.0 {
                ms
            } else {
                0.9 * self.frame_ms + 0.1 * ms
            };
        }
        self.last_frame = Some(now);
        if self
            .shown_at
            .is_none_or(|t| now - t >= Duration::from_millis(250))
        {
            self.shown_frame_ms = self.frame_ms;
            self.shown_at = Some(now);
        }
        Ok(())
    }
}

impl ApplicationHandler<()> for App {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.gpu.is_none()
            && let Err(e) = self.init(el)
        {
            self.failure = Some(e);
            el.exit();
        }
    }

    fn user_event(&mut self, _el: &ActiveEventLoop, _: ()) {
        if let Some(g) = &self.gpu {
            g.window.request_redraw();
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(gpu) = self.gpu.as_mut() else {
            return;
        };
        match event {
            WindowEvent::CloseRequested => el.exit(),
            // A file dropped on the window opens in its place (winit
            // delivers files only: a dropped URL does nothing).
            WindowEvent::DroppedFile(path) => {
                self.open(path.display().to_string());
                if let Some(g) = &self.gpu {
                    g.window.request_redraw();
                }
            }
            WindowEvent::Resized(s) => {
                gpu.config.width = s.width.max(1);
                gpu.config.height = s.height.max(1);
                gpu.surface.configure(&gpu.ctx.device, &gpu.config);
                gpu.window.request_redraw();
            }
            WindowEvent::RedrawRequested => {
                // --compare: the photo nearest the opening view, once every term is in.
                if self.args.compare && !self.compared && self.status.done_at.is_some() {
                    self.compared = true;
                    let i = self.nearest_camera();
                    self.compare_with(i);
                }
                if let Err(e) = self.measure_psnr() {
                    self.status.note = Some(format!("PSNR: {e}"));
                }
                if let Some(c) = &self.compare
                    && let Some((k, p)) = c.psnr
                    && self.args.compare
                    && !self.printed
                {
                    self.printed = true;
                    let (cam, split) = &self.cameras[c.index];
                    say!("compare: {} ({split}), K = {k}: {p:.3} dB", cam.name);
                }
                if let Err(e) = self.frame() {
                    self.failure = Some(e);
                    el.exit();
                    return;
                }
                if let (Some(q), Some(done)) = (self.args.quit_after, self.status.done_at)
                    && done.elapsed().as_secs_f64() >= q
                {
                    el.exit();
                }
                // Continuous frames: the display's frame time is a live figure.
                if let Some(g) = &self.gpu {
                    g.window.request_redraw();
                }
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                match event.logical_key {
                    Key::Named(NamedKey::Escape) => el.exit(),
                    Key::Character(c) if c.eq_ignore_ascii_case("r") => {
                        self.orbit = Orbit::open(&self.opening, self.orbit.axis);
                        self.moved = false;
                    }
                    Key::Character(c) if c.eq_ignore_ascii_case("s") => {
                        self.shot = true;
                        gpu.window.request_redraw();
                    }
                    Key::Character(c) if c.eq_ignore_ascii_case("p") => {
                        if self.compare.is_some() {
                            self.compare = None;
                        } else if self.cameras.is_empty() {
                            self.status.note = Some(
                                "no capture to compare with: lfm view ARCHIVE --capture DIR".into(),
                            );
                        } else {
                            let i = self.nearest_camera();
                            self.compare_with(i);
                        }
                    }
                    Key::Character(c) if (c == "," || c == ".") && self.compare.is_some() => {
                        let n = self.cameras.len();
                        let i = self.compare.as_ref().map_or(0, |c| c.index);
                        self.compare_with(if c == "." {
                            (i + 1) % n
                        } else {
                            (i + n - 1) % n
                        });
                    }
                    Key::Character(c) if c.eq_ignore_ascii_case("u") => {
                        let next = match self.orbit.axis {
                            Up::Archive => Up::Y,
                            Up::Y => Up::Z,
                            Up::Z => Up::Archive,
                        };
                        self.orbit = Orbit::open(&self.opening, next);
                        self.moved = next != Up::Archive;
                    }
                    _ => {}
                }
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => {
                self.dragging = (state == ElementState::Pressed).then_some(self.cursor);
                // Orbiting leaves the photo.
                if state == ElementState::Pressed {
                    self.compare = None;
                }
            }
            WindowEvent::CursorMoved { position, .. } => {
                self.cursor = (position.x, position.y);
                if let Some((x0, y0)) = self.dragging {
                    let h = gpu.config.height.max(1) as f64;
                    self.orbit
                        .drag((position.x - x0) / h, (position.y - y0) / h);
                    self.moved = true;
                    self.dragging = Some(self.cursor);
                }
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y as f64,
                    MouseScrollDelta::PixelDelta(p) => p.y / 40.0,
                };
                self.orbit.zoom(lines);
                self.moved = true;
            }
            _ => {}
        }
    }
}

impl App {
    /// The capture camera whose direction from the orbit's target is nearest the eye's.
    fn nearest_camera(&self) -> usize {
        let (eye, target) = (self.orbit.eye(), self.orbit.target());
        let d = (eye - target).normalize_or_zero();
        let mut best = (0, f64::NEG_INFINITY);
        for (i, (c, _)) in self.cameras.iter().enumerate() {
            let s = (c.center() - target).normalize_or_zero().dot(d);
            if s > best.1 {
                best = (i, s);
            }
        }
        best.0
    }

    /// Compares with camera `i`'s photo.
    fn compare_with(&mut self, i: usize) {
        use lfm::capture::Photo;
        let cam = &self.cameras[i].0;
        match cam.load_image() {
            Ok(img) => {
                let rgba = img
                    .pixels
                    .iter()
                    .flat_map(|p| {
                        let b = |v: f32| {
                            (lfm::model::linear_to_srgb(v.clamp(0.0, 1.0)) * 255.0).round() as u8
                        };
                        [b(p[0]), b(p[1]), b(p[2]), 255]
                    })
                    .collect();
                self.compare = Some(Compare {
                    index: i,
                    rgba,
                    size: (img.width, img.height),
                    psnr: None,
                });
            }
            Err(e) => self.status.note = Some(format!("photo: {e}")),
        }
    }

    /// The PSNR of the compared photo against the render from its camera at
    /// its size, on `lfm eval`'s rule; measured again when terms arrive.
    fn measure_psnr(&mut self) -> Result<()> {
        use lfm::capture::Photo;
        let (Some(c), Some(gpu)) = (self.compare.as_mut(), self.gpu.as_ref()) else {
            return Ok(());
        };
        let terms = gpu.model.as_ref().map_or(0, |m| m.terms_ready());
        if c.psnr.is_some_and(|(k, _)| k == terms) {
            return Ok(());
        }
        let cam = &self.cameras[c.index].0;
        let (device, queue) = (&gpu.ctx.device, &gpu.ctx.queue);
        let r = self.measure.get_or_insert_with(|| {
            Renderer::new(device, lfm::render::gpu::FLOAT_TARGET, Output::Float)
        });
        let target = lfm::render::gpu::FloatTarget::new(device, cam.width, cam.height);
        let mut enc = device.create_command_encoder(&Default::default());
        r.render(
            device,
            queue,
            &mut enc,
            gpu.model.as_ref(),
            cam,
            gpu.bounds,
            usize::MAX,
            &target.view,
        );
        let img = target.read(device, queue, enc)?;
        let photo = cam.load_image()?;
        let mut sse = lfm::eval::Sse::default();
        lfm::eval::image_sse(&img, &photo, &mut sse);
        c.psnr = Some((terms, sse.psnr()));
        Ok(())
    }

    /// Beside the archive (in the working folder for a URL), named by
    /// the camera (the default view's, or "view" once the orbit moved)
    /// and the terms shown: `teapot-r_012-k4.png`.
    fn screenshot_name(&self) -> std::path::PathBuf {
        let camera = match (&self.opening.view, self.moved) {
            (Some(v), false) => v.camera.clone(),
            _ => "view".into(),
        };
        let camera: String = camera
            .chars()
            .map(|c| {
                if c.is_alphanumeric() || "-_.".contains(c) {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let k = self.status.terms;
        if lfm::client::http::is_url(&self.args.archive) {
            let stem = self
                .args
                .archive
                .trim_end_matches('/')
                .rsplit('/')
                .next()
                .unwrap_or("archive")
                .trim_end_matches(".lfm")
                .to_string();
            std::path::PathBuf::from(format!("{stem}-{camera}-k{k}.png"))
        } else {
            let path = std::path::Path::new(&self.args.archive);
            let stem = path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("archive");
            path.with_file_name(format!("{stem}-{camera}-k{k}.png"))
        }
    }
}

/// Copies `texture` (the frame, drawn and submitted) out and writes it to
/// `path` as an 8-bit sRGB PNG.
fn screenshot(gpu: &Gpu, texture: &wgpu::Texture, path: &std::path::Path) -> Result<()> {
    if !texture.usage().contains(wgpu::TextureUsages::COPY_SRC) {
        anyhow::bail!("this window's surface cannot be copied from");
    }
    let (w, h) = (texture.width(), texture.height());
    let enc = gpu.ctx.device.create_command_encoder(&Default::default());
    let data = lfm::render::gpu::read_texture(&gpu.ctx.device, &gpu.ctx.queue, enc, texture, 4)?;
    // The surface holds sRGB bytes already (drawn through an sRGB view).
    let bgra = matches!(
        texture.format().remove_srgb_suffix(),
        wgpu::TextureFormat::Bgra8Unorm
    );
    let mut rgba = Vec::with_capacity((w * h * 4) as usize);
    for px in data.chunks_exact(4) {
        let (r, b) = if bgra { (px[2], px[0]) } else { (px[0], px[2]) };
        rgba.extend_from_slice(&[r, px[1], b, 255]);
    }
    let png = lfm::png::write_png_rgba8(w, h, &rgba)?;
    lfm::fsio::write_atomic(path, &png)?;
    Ok(())
}

pub fn run(args: ViewArgs) -> Result<()> {
    let cameras = match &args.capture {
        Some(dir) => {
            let c = lfm::capture::Capture::open(dir)?;
            let mut cams: Vec<_> = c.train.into_iter().map(|x| (x, "train")).collect();
            cams.extend(c.test.into_iter().map(|x| (x, "test")));
            say!(
                "capture: {} cameras from {} (P compares)",
                cams.len(),
                dir.display()
            );
            cams
        }
        None => Vec::new(),
    };
    let event_loop = EventLoop::<()>::with_user_event()
        .build()
        .context("starting the window system (is DISPLAY set? under CI use xvfb-run)")?;
    event_loop.set_control_flow(ControlFlow::Wait);
    let mut app = App {
        proxy: event_loop.create_proxy(),
        args,
        gpu: None,
        updates: None,
        status: Status::default(),
        orbit: Orbit::open(&Opening::default(), Up::Archive),
        opening: Opening::default(),
        shot: false,
        moved: false,
        dragging: None,
        cursor: (0.0, 0.0),
        started: Instant::now(),
        last_frame: None,
        frame_ms: 0.0,
        shown_frame_ms: 0.0,
        shown_at: None,
        failure: None,
        cameras,
        compare: None,
        measure: None,
        compared: false,
        printed: false,
    };
    event_loop.run_app(&mut app).context("running the window")?;
    if let Some(e) = app.failure {
        return Err(e);
    }
    if let Some(t) = app.status.first_frame_with_terms {
        say!("first frame with a term at {:.2} s", t.as_secs_f64());
    }
    Ok(())
}
