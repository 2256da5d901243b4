//! Offscreen rendering: what `lfm render`, `lfm bench render` and the tests use.

use super::{
    Context, GeometryData, GpuError, GpuModel, Output, Renderer, TermUpload, pack_term, readback,
};
use crate::model::{Camera, Model};

/// Offscreen rendering to linear RGB: a context, a float-output renderer
/// and the current model.
pub struct Headless {
    /// The device.
    pub ctx: Context,
    renderer: Renderer,
    model: Option<GpuModel>,
    bounds: (glam::DVec3, f64),
    /// The last output target, reused while the size stays.
    target: Option<readback::FloatTarget>,
}

impl Headless {
    /// A headless renderer on the default adapter.
    pub fn new() -> Result<Headless, GpuError> {
        Self::with_context(Context::headless()?)
    }

    /// A headless renderer on a given context.
    pub fn with_context(ctx: Context) -> Result<Headless, GpuError> {
        let renderer = Renderer::new(&ctx.device, readback::FLOAT_TARGET, Output::Float);
        Ok(Headless {
            ctx,
            renderer,
            model: None,
            bounds: (glam::DVec3::ZERO, 1.0),
            target: None,
        })
    }

    /// Allocates a model with room for `layers` terms (no terms uploaded).
    pub fn set_geometry(
        &mut self,
        data: &GeometryData,
        bounds: (glam::DVec3, f64),
    ) -> Result<(), GpuError> {
        self.model = Some(GpuModel::new(
            &self.ctx.device,
            self.renderer.layouts(),
            data,
        )?);
        self.bounds = bounds;
        Ok(())
    }

    /// Terms per draw (see [`Renderer::set_terms_per_draw`]).
    pub fn set_terms_per_draw(&mut self, batch: u32) {
        self.renderer.set_terms_per_draw(batch);
    }

    /// Uploads a packed term slot.
    pub fn upload(&mut self, up: &TermUpload) -> Result<(), GpuError> {
        let model = self
            .model
            .as_mut()
            .ok_or_else(|| GpuError::Model("a term before the geometry".into()))?;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        model.apply(&self.ctx.device, self.renderer.layouts(), &mut enc, up)?;
        self.ctx.queue.submit([enc.finish()]);
        self.ctx
            .take_error()
            .map_or(Ok(()), |e| Err(GpuError::Device(e)))
    }

    /// Uploads a whole decoded model (every term it holds).
    pub fn load(&mut self, model: &Model) -> Result<(), GpuError> {
        let layers = model
            .maps
            .iter()
            .flat_map(|m| m.channels.iter().map(Vec::len))
            .max()
            .unwrap_or(0) as u32;
        let limits = self.ctx.device.limits();
        let cells = super::layout::ViewCells::of(&model.geometry, &model.maps);
        let data = GeometryData::new(&model.geometry, &model.coarse, layers, cells, &limits)?;
        self.set_geometry(&data, crate::render::bounding_sphere(&model.geometry))?;
        for slot in 0..layers as usize {
            let up = pack_term(
                &self.ctx.device,
                &data.layout,
                &model.geometry,
                &model.maps,
                slot,
            )?;
            self.upload(&up)?;
        }
        Ok(())
    }

    /// The model, once set.
    pub fn model(&self) -> Option<&GpuModel> {
        self.model.as_ref()
    }

    /// Records a frame of `cam` at `terms` terms into the output target
    /// (made, or remade at a new size, here).
    fn record(&mut self, cam: &Camera, terms: usize) -> wgpu::CommandEncoder {
        let size = (cam.width.max(1), cam.height.max(1));
        if self.target.as_ref().is_none_or(|t| t.size != size) {
            self.target = Some(readback::FloatTarget::new(&self.ctx.device, size.0, size.1));
        }
        let target = self.target.as_ref().expect("just set");
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.renderer.render(
            &self.ctx.device,
            &self.ctx.queue,
            &mut enc,
            self.model.as_ref(),
            cam,
            self.bounds,
            terms,
            &target.view,
        );
        enc
    }

    /// Median seconds per frame of `n` frames of `cam` at `terms` terms, each
    /// recorded, submitted and waited for (no readback): what a window pays
    /// per frame, less presenting.
    pub fn frame_seconds(&mut self, cam: &Camera, terms: usize, n: usize) -> Result<f64, GpuError> {
        let mut frame = || -> Result<f64, GpuError> {
            let start = std::time::Instant::now();
            let enc = self.record(cam, terms);
            self.ctx.queue.submit([enc.finish()]);
            self.ctx
                .device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| GpuError::Device(format!("waiting for a frame: {e}")))?;
            Ok(start.elapsed().as_secs_f64())
        };
        // One frame first: pipelines compile and targets appear on first use.
        frame()?;
        // The median: this machine's other work stalls single frames.
        let mut times = (0..n.max(1))
            .map(|_| frame())
            .collect::<Result<Vec<_>, _>>()?;
        times.sort_by(f64::total_cmp);
        Ok(times[times.len() / 2])
    }

    /// Renders `cam` with the first `terms` terms: linear RGB per pixel,
    /// `None` where no surface is (as the CPU renderer returns).
    pub fn render(
        &mut self,
        cam: &Camera,
        terms: usize,
    ) -> Result<Vec<Option<[f32; 3]>>, GpuError> {
        let enc = self.record(cam, terms);
        let target = self.target.as_ref().expect("record sets it");
        let img = target.read(&self.ctx.device, &self.ctx.queue, enc)?;
        match self.ctx.take_error() {
            Some(e) => Err(GpuError::Device(e)),
            None => Ok(img),
        }
    }
}
