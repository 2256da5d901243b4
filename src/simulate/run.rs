//! Simulating a capture: the mesh, every view rendered, the files written.

use super::{
    Effect, MeshSpec, RenderStats, Renderer, Result, Scene, SimulateError, rig_cameras, shapes,
};
use crate::capture::{self, Mesh};
use crate::fsio::write_atomic;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// How to run the simulator.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Time each effect (small overhead) and report it.
    pub timed: bool,
    /// Replace an existing output folder.
    pub force: bool,
    /// Show a progress bar on stderr (hidden when stderr is not a terminal).
    pub progress: bool,
}

/// What a simulation did.
#[derive(Debug, Clone)]
pub struct Report {
    /// Train views written.
    pub train: usize,
    /// Test views written.
    pub test: usize,
    /// Triangles in the mesh.
    pub triangles: usize,
    /// Summed work counters and per-effect CPU time.
    pub stats: RenderStats,
    /// CPU time spent encoding and writing PNGs.
    pub write_time: Duration,
    /// Wall-clock time of the whole run.
    pub wall_time: Duration,
    /// The effects computed.
    pub effects: Vec<Effect>,
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} train + {} test views of {} triangles in {:.2} s wall",
            self.train,
            self.test,
            self.triangles,
            self.wall_time.as_secs_f64()
        )?;
        writeln!(
            f,
            "{} camera rays, {} shadow rays",
            self.stats.primary_rays, self.stats.shadow_rays
        )?;
        writeln!(f, "CPU time per stage (summed over threads):")?;
        writeln!(
            f,
            "  {:<12} {:>9.2} s",
            "visibility",
            self.stats.visibility.as_secs_f64()
        )?;
        for (i, e) in Effect::ALL.iter().enumerate() {
            if self.effects.contains(e) {
                writeln!(
                    f,
                    "  {:<12} {:>9.2} s",
                    e.name(),
                    self.stats.effects[i].as_secs_f64()
                )?;
            } else {
                writeln!(f, "  {:<12} {:>9} (not in the scene)", e.name(), "-")?;
            }
        }
        write!(
            f,
            "  {:<12} {:>9.2} s",
            "png write",
            self.write_time.as_secs_f64()
        )
    }
}

/// Builds the scene's mesh; file paths are relative to `scene_dir`.
pub fn build_mesh(scene: &Scene, scene_dir: &Path) -> Result<Mesh> {
    let (pos, tris) = match &scene.mesh {
        MeshSpec::Sphere { radius, detail } => {
            let (mut p, t) = shapes::geodesic_sphere(*detail);
            p.iter_mut().for_each(|v| *v *= *radius);
            (p, t)
        }
        MeshSpec::Torus {
            major_radius,
            minor_radius,
            segments,
            rings,
        } => shapes::torus(*major_radius, *minor_radius, *segments, *rings),
        MeshSpec::Blob {
            radius,
            detail,
            dimple_depth,
        } => shapes::blob(*radius, *detail, *dimple_depth),
        MeshSpec::File { path, normalize } => {
            let mut mesh = Mesh::read(&scene_dir.join(path))?;
            if *normalize {
                let bb = mesh.bounds();
                let c = bb.center();
                let r = mesh
                    .positions
                    .iter()
                    .map(|p| (*p - c).length())
                    .fold(0.0, f32::max)
                    .max(1e-12);
                mesh.positions.iter_mut().for_each(|p| *p = (*p - c) / r);
            }
            return Ok(mesh);
        }
    };
    Ok(shapes::to_mesh(pos, tris))
}

/// Runs a scene and writes the capture to `out`: `mesh.obj`,
/// `transforms_{train,test}.json`, `{train,test}/r_NNN.png` and `scene.toml`
/// (the scene text as given). The folder appears only once complete.
pub fn simulate(
    scene: &Scene,
    scene_text: &str,
    scene_dir: &Path,
    out: &Path,
    opts: &Options,
) -> Result<Report> {
    let start = Instant::now();
    let out_err = |msg: String| SimulateError::Output {
        path: out.to_path_buf(),
        msg,
    };
    if out.exists() && !opts.force {
        let empty = std::fs::read_dir(out)
            .map(|mut d| d.next().is_none())
            .unwrap_or(false);
        if !empty {
            return Err(out_err("already exists; pass --force to replace it".into()));
        }
    }
    let mesh = build_mesh(scene, scene_dir)?;
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent)
        .map_err(|e| out_err(format!("cannot create the parent folder: {e}")))?;
    let tmp = tempfile::Builder::new()
        .prefix(".lfm-simulate-")
        .tempdir_in(&parent)
        .map_err(|e| out_err(format!("cannot create a temporary folder beside it: {e}")))?;
    let root = tmp.path();
    for sub in ["train", "test"] {
        std::fs::create_dir(root.join(sub))
            .map_err(|e| out_err(format!("cannot create {sub}/: {e}")))?;
    }
    let (train, test) = rig_cameras(scene, root);
    let mut renderer = Renderer::new(scene, &mesh);
    renderer.timed = opts.timed;

    let total_rows: u64 = train.iter().chain(&test).map(|c| c.height as u64).sum();
    let bar = if opts.progress {
        indicatif::ProgressBar::new(total_rows)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("simulate {bar:40} {percent:>3}% {msg} eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let write_ns = AtomicU64::new(0);
    let all: Vec<&crate::model::Camera> = train.iter().chain(&test).collect();
    // Views in parallel: each is rendered and written by one thread, so the
    // bytes do not depend on scheduling, and at most one image per thread is in memory.
    let results: Vec<Result<RenderStats>> = all
        .par_iter()
        .map(|cam| {
            let w = cam.width as usize;
            let mut rgba = vec![0u8; w * cam.height as usize * 4];
            let mut stats = RenderStats::default();
            for (y, row) in rgba.chunks_mut(w * 4).enumerate() {
                renderer.render_row(cam, y, row, &mut stats);
                bar.inc(1);
            }
            let t = Instant::now();
            let png = crate::png::write_png_rgba8(cam.width, cam.height, &rgba)
                .map_err(|e| out_err(format!("PNG encoding failed: {e}")))?;
            write_atomic(&cam.image_path, &png)?;
            write_ns.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
            Ok(stats)
        })
        .collect();
    bar.finish_and_clear();
    let mut stats = RenderStats::default();
    for r in results {
        stats.add(&r?);
    }
    write_atomic(&root.join("mesh.obj"), capture::write_obj(&mesh).as_bytes())?;
    write_atomic(
        &root.join("transforms_train.json"),
        capture::nerf::to_json(&train, root).as_bytes(),
    )?;
    write_atomic(
        &root.join("transforms_test.json"),
        capture::nerf::to_json(&test, root).as_bytes(),
    )?;
    write_atomic(&root.join("scene.toml"), scene_text.as_bytes())?;

    let kept = tmp.keep();
    if out.exists() {
        std::fs::remove_dir_all(out).map_err(|e| out_err(format!("cannot replace it: {e}")))?;
    }
    std::fs::rename(&kept, out).map_err(|e| {
        let _ = std::fs::remove_dir_all(&kept);
        out_err(format!("cannot move the finished capture into place: {e}"))
    })?;
    let mut effects = scene.effects.clone();
    effects.sort();
    effects.dedup();
    Ok(Report {
        train: train.len(),
        test: test.len(),
        triangles: mesh.triangles.len(),
        stats,
        write_time: Duration::from_nanos(write_ns.load(Ordering::Relaxed)),
        wall_time: start.elapsed(),
        effects,
    })
}
