//! Simulating a capture: the mesh, every view rendered, the files written.

use super::flaws::{self, Development};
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
    /// What the flaws did to each training photo and to the mesh.
    pub flaws: FlawReport,
}

/// The flaws as drawn: what the capture's files carry that the truth lacks.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FlawReport {
    /// Per training photo: the RMS distance in pixels between where the
    /// written and the true camera put the mesh's vertices (`pose_error`).
    pub reprojection_px: Vec<f64>,
    /// Per training photo: its linear gain per channel (`exposure`).
    pub gains: Vec<[f32; 3]>,
    /// Triangles of the mesh the capture carries, when it is not the
    /// rendered one (`mesh_error`).
    pub mesh_triangles: Option<usize>,
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0);
    for x in v {
        s += x * x;
        n += 1;
    }
    if n > 0 { (s / n as f64).sqrt() } else { 0.0 }
}

impl std::fmt::Display for FlawReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if !self.reprojection_px.is_empty() {
            let r = rms(self.reprojection_px.iter().copied());
            let (worst, at) = self
                .reprojection_px
                .iter()
                .enumerate()
                .fold((0.0, 0), |b, (i, &x)| if x > b.0 { (x, i) } else { b });
            writeln!(
                f,
                "pose error: {r:.2} px RMS reprojection over the training photos, worst {worst:.2} px (photo {at})"
            )?;
        }
        if !self.gains.is_empty() {
            let logs = self
                .gains
                .iter()
                .map(|g| ((g[0] + g[1] + g[2]) as f64 / 3.0).ln());
            let spread = rms(logs);
            let lo = self
                .gains
                .iter()
                .map(|g| g[1])
                .fold(f32::INFINITY, f32::min);
            let hi = self.gains.iter().map(|g| g[1]).fold(0.0, f32::max);
            writeln!(
                f,
                "exposure: log gain RMS {spread:.3}, green gain {lo:.3} to {hi:.3}"
            )?;
        }
        if let Some(t) = self.mesh_triangles {
            writeln!(f, "mesh error: the capture's mesh has {t} triangles")?;
        }
        Ok(())
    }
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
        )?;
        let flaws = self.flaws.to_string();
        if !flaws.is_empty() {
            write!(f, "\n{}", flaws.trim_end())?;
        }
        Ok(())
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
                let c = mesh.bounds().center();
                let r = mesh.radius().max(1e-12);
                mesh.positions.iter_mut().for_each(|p| *p = (*p - c) / r);
            }
            return Ok(mesh);
        }
    };
    Ok(shapes::to_mesh(pos, tris))
}

/// Refuses an output folder that holds something, unless `force`.
pub(super) fn check_output(out: &Path, force: bool) -> Result<()> {
    if out.exists() && !force {
        let empty = std::fs::read_dir(out)
            .map(|mut d| d.next().is_none())
            .unwrap_or(false);
        if !empty {
            return Err(SimulateError::Output {
                path: out.to_path_buf(),
                msg: "already exists; pass --force to replace it".into(),
            });
        }
    }
    Ok(())
}

/// A temporary folder beside `out`, with `train/` and `test/`, where a
/// capture is written before [`publish`] moves it into place.
pub(super) fn stage(out: &Path, prefix: &str) -> Result<tempfile::TempDir> {
    let out_err = |msg: String| SimulateError::Output {
        path: out.to_path_buf(),
        msg,
    };
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent)
        .map_err(|e| out_err(format!("cannot create the parent folder: {e}")))?;
    let tmp = tempfile::Builder::new()
        .prefix(prefix)
        .tempdir_in(&parent)
        .map_err(|e| out_err(format!("cannot create a temporary folder beside it: {e}")))?;
    for sub in ["train", "test"] {
        std::fs::create_dir(tmp.path().join(sub))
            .map_err(|e| out_err(format!("cannot create {sub}/: {e}")))?;
    }
    Ok(tmp)
}

/// Writes a NeRF capture's mesh and transforms into `root` (the photos are
/// the caller's).
pub(super) fn write_layout(
    root: &Path,
    mesh: &Mesh,
    train: &[crate::model::Camera],
    test: &[crate::model::Camera],
) -> Result<()> {
    write_atomic(&root.join("mesh.obj"), capture::write_obj(mesh).as_bytes())?;
    write_atomic(
        &root.join("transforms_train.json"),
        capture::nerf::to_json(train, root).as_bytes(),
    )?;
    write_atomic(
        &root.join("transforms_test.json"),
        capture::nerf::to_json(test, root).as_bytes(),
    )?;
    Ok(())
}

/// Moves a finished capture into place at `out` (replacing what is there).
pub(super) fn publish(tmp: tempfile::TempDir, out: &Path) -> Result<()> {
    let out_err = |msg: String| SimulateError::Output {
        path: out.to_path_buf(),
        msg,
    };
    let kept = tmp.keep();
    if out.exists() {
        std::fs::remove_dir_all(out).map_err(|e| out_err(format!("cannot replace it: {e}")))?;
    }
    std::fs::rename(&kept, out).map_err(|e| {
        let _ = std::fs::remove_dir_all(&kept);
        out_err(format!("cannot move the finished capture into place: {e}"))
    })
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
    check_output(out, opts.force)?;
    let mesh = build_mesh(scene, scene_dir)?;
    let tmp = stage(out, ".lfm-simulate-")?;
    let root = tmp.path();
    let (train, test) = rig_cameras(scene, root);
    let mut renderer = Renderer::new(scene, &mesh);
    renderer.timed = opts.timed;
    let mut stats = RenderStats::default();
    let mut flaw_report = FlawReport::default();
    // The capture's mesh and training poses as written: the truth unless
    // the scene lists their flaws.
    let t = Instant::now();
    let written_mesh = scene.mesh_error.as_ref().map(|m| flaws::degrade(&mesh, m));
    stats.effects[Effect::MeshError.index()] += t.elapsed();
    flaw_report.mesh_triangles = written_mesh.as_ref().map(|m| m.triangles.len());
    let t = Instant::now();
    let written_train = match &scene.pose_error {
        Some(p) => {
            let (cams, px) = flaws::perturb_all(&train, &mesh, p);
            flaw_report.reprojection_px = px;
            cams
        }
        None => train.clone(),
    };
    stats.effects[Effect::PoseError.index()] += t.elapsed();
    let developments = flaws::developments(scene, train.len());
    if scene.exposure.is_some() {
        flaw_report.gains = developments.iter().map(|d| d.gain).collect();
    }
    let exact = Development::identity();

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
        .enumerate()
        .map(|(i, cam)| {
            let w = cam.width as usize;
            let mut rgba = vec![0u8; w * cam.height as usize * 4];
            let mut stats = RenderStats::default();
            // Training photos are developed with their flaws; test views
            // stay the truth.
            let dev = developments.get(i).unwrap_or(&exact);
            for (y, row) in rgba.chunks_mut(w * 4).enumerate() {
                renderer.render_row_developed(cam, y, row, &mut stats, dev);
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
    for r in results {
        stats.add(&r?);
    }
    write_layout(
        root,
        written_mesh.as_ref().unwrap_or(&mesh),
        &written_train,
        &test,
    )?;
    write_atomic(&root.join("scene.toml"), scene_text.as_bytes())?;

    publish(tmp, out)?;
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
        flaws: flaw_report,
    })
}
