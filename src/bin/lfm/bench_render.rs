//! `lfm bench render`: GPU frames per second per size and K beside the CPU
//! reference renderer's frame time, and the time from the first byte to the
//! first frame and to the last term over a throttled read. Figures, not tests.

use anyhow::{Context, Result};
use lfm::client::LoadStatus;
use lfm::render::gpu::Headless;
use lfm::render::gpu::feed::{self, Update};
use std::time::Instant;

pub fn run(archive: &std::path::Path, sizes: &[u32], frames: usize, rate: u64) -> Result<()> {
    let (asm, status) = lfm::archive::read_file(archive, None)?;
    if let Some(why) = status.stopped {
        eprintln!(
            "{}: {why}; benchmarking the {} complete terms",
            archive.display(),
            status.complete_terms
        );
    }
    let model = asm
        .into_model()
        .with_context(|| format!("{}: no geometry", archive.display()))?;
    let g = &model.geometry;
    let kmax = model.term_counts().iter().map(|t| t[0]).max().unwrap_or(0);
    let mut gpu = Headless::new()?;
    gpu.load(&model)?;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    println!(
        "GPU: {}; CPU reference: {} threads",
        gpu.ctx.describe(),
        rayon::current_num_threads()
    );
    println!(
        "{} triangles, {} elements, {} terms; GPU memory {:.1} MB (terms {} MB)",
        g.triangles.len(),
        g.elements.len(),
        kmax,
        gpu.model().map_or(0, |m| m.gpu_bytes()) as f64 / 1e6,
        crate::per_term_mb(&gpu.model().map(|m| m.term_bytes()).unwrap_or_default())
    );
    println!();
    println!(
        "| size | K | GPU ms/frame | GPU fps | one pass per term, ms | CPU ms/frame | GPU / CPU |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for &side in sizes {
        // Closer than the overview camera: the object fills most of the
        // frame, as in a viewer.
        let (centre, radius) = lfm::render::bounding_sphere(g);
        let cam = lfm::model::Camera::look_at(
            "bench".into(),
            Default::default(),
            centre + glam::DVec3::Z * (2.0 * radius),
            centre,
            glam::DVec3::Y,
            60f64.to_radians(),
            side,
            side,
        );
        // K = 0: the pre-pass and the resolve alone, the fixed cost of a frame.
        for k in 0..=kmax {
            // The default (every term of a group in one draw), then the
            // paper's one additive pass per term.
            let gpu_s = gpu.frame_seconds(&cam, k, frames)?;
            gpu.set_terms_per_draw(1);
            let multi_s = gpu.frame_seconds(&cam, k, frames)?;
            gpu.set_terms_per_draw(lfm::render::gpu::renderer::DEFAULT_BATCH);
            let t = Instant::now();
            let terms = vec![[k; 3]; g.elements.len()];
            let _ = lfm::render::render(
                g,
                &bvh,
                &lfm::model::Truncated {
                    model: &model,
                    terms: &terms,
                },
                &cam,
            );
            let cpu_s = t.elapsed().as_secs_f64();
            println!(
                "| {side}² | {k} | {:.1} | {:.1} | {:.1} | {:.0} | {:.1}× |",
                gpu_s * 1e3,
                1.0 / gpu_s,
                multi_s * 1e3,
                cpu_s * 1e3,
                cpu_s / gpu_s
            );
        }
    }
    // Over a throttled read: first byte to first frame (geometry), to the
    // first frame with term 1, and to the last term's frame.
    let src =
        lfm::client::loader::Throttled::new(lfm::client::loader::FileSource::open(archive)?, rate);
    let mut client = Headless::new()?;
    let limits = client.ctx.device.limits();
    let start = Instant::now();
    let rx = feed::spawn(src, None, client.ctx.device.clone(), limits, || {});
    let cam = lfm::render::overview_camera(g, 512, 512);
    let (mut first, mut term1, mut last) = (None, None, None);
    for u in rx {
        match u {
            Update::Geometry { data, bounds, .. } => {
                client.set_geometry(&data, bounds)?;
                client.frame_seconds(&cam, 0, 1)?;
                first = Some(start.elapsed());
            }
            Update::Term { k, uploads, .. } => {
                for up in &uploads {
                    client.upload(up)?;
                }
                client.frame_seconds(&cam, k, 1)?;
                if k == 1 {
                    term1 = Some(start.elapsed());
                }
                last = Some((k, start.elapsed()));
            }
            Update::Status(LoadStatus::Failed(e)) => anyhow::bail!("{}: {e}", archive.display()),
            _ => {}
        }
    }
    let s = |d: Option<std::time::Duration>| {
        d.map_or("-".into(), |d| format!("{:.2} s", d.as_secs_f64()))
    };
    println!();
    println!(
        "at {:.1} MB/s: first frame (geometry) {}, term 1 {}, last term ({}) {}",
        rate as f64 / 1e6,
        s(first),
        s(term1),
        last.map_or(0, |l| l.0),
        s(last.map(|l| l.1))
    );
    Ok(())
}
