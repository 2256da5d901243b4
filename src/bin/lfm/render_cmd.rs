//! `lfm render`: the GPU renderer offscreen, fed progressively, one PNG per
//! camera (per completed term with `--every-term`), and with a capture
//! `psnr.csv` against its test photos computed as `lfm eval` does.

use crate::orbit::{Opening, Orbit, Up};
use anyhow::{Context, Result, bail};
use lfm::capture::{Capture, Photo};
use lfm::client::LoadStatus;
use lfm::eval::{Sse, image_sse};
use lfm::model::Camera;
use lfm::render::gpu::Headless;
use lfm::render::gpu::feed::{self, Update};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to render.
pub struct RenderArgs {
    pub archive: String,
    /// `None` with `orbit`.
    pub cameras: Option<PathBuf>,
    /// Frames of a turn about the archive's up axis from its default view.
    pub orbit: Option<usize>,
    pub out: PathBuf,
    pub terms: Option<usize>,
    pub every_term: bool,
    pub size: Option<(u32, u32)>,
    pub stream: bool,
    pub rate: Option<u64>,
}

/// Parses `WxH`.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?}: expected WIDTHxHEIGHT, e.g. 512x512"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| (1..=8192).contains(&n))
            .ok_or_else(|| format!("{s:?}: sides must be whole numbers from 1 to 8192"))
    };
    Ok((p(w)?, p(h)?))
}

/// A camera's intrinsics scaled to another image size.
pub fn resized(cam: &Camera, (w, h): (u32, u32)) -> Camera {
    let (sx, sy) = (w as f64 / cam.width as f64, h as f64 / cam.height as f64);
    Camera {
        width: w,
        height: h,
        fx: cam.fx * sx,
        fy: cam.fy * sy,
        cx: cam.cx * sx,
        cy: cam.cy * sy,
        ..cam.clone()
    }
}

/// The cameras of a capture folder (its test views, with their photos) or
/// of a transforms.json file (no photos).
fn cameras(path: &Path) -> Result<(Vec<Camera>, bool)> {
    if path.is_dir() {
        let cap = Capture::open(path)
            .with_context(|| format!("{}: reading the capture", path.display()))?;
        if cap.test.is_empty() {
            bail!(
                "{}: the capture has no test views to render",
                path.display()
            );
        }
        Ok((cap.test, true))
    } else {
        let cams = lfm::capture::nerf::read_file(path)
            .with_context(|| format!("{}: reading cameras", path.display()))?;
        if cams.is_empty() {
            bail!("{}: no cameras", path.display());
        }
        Ok((cams, false))
    }
}

/// `n` frames of a turn about the archive's up axis, the first at its
/// default view, named `orbit-000` …
fn orbit_cameras(o: &Opening, n: usize, size: (u32, u32)) -> Vec<Camera> {
    let mut orbit = Orbit::open(o, Up::Archive);
    (0..n)
        .map(|i| {
            let mut c = orbit.camera(size);
            c.name = format!("orbit-{i:03}");
            orbit.turn(std::f64::consts::TAU / n as f64);
            c
        })
        .collect()
}

pub fn run(a: RenderArgs) -> Result<()> {
    if a.every_term && a.terms.is_some() {
        bail!("--terms and --every-term exclude each other");
    }
    let (mut cams, have_photos) = match (&a.cameras, a.orbit) {
        (Some(path), None) => cameras(path)?,
        // The turn's cameras come with the geometry (the manifest's view).
        (None, Some(n)) if n >= 1 => (Vec::new(), false),
        (None, Some(_)) => bail!("--orbit needs at least one frame"),
        _ => bail!("give either --cameras or --orbit N"),
    };
    let mut compare = have_photos;
    if let Some(size) = a.size {
        if compare && cams.iter().any(|c| (c.width, c.height) != size) {
            eprintln!("lfm render: --size differs from the photos; no psnr.csv");
            compare = false;
        }
        cams = cams.iter().map(|c| resized(c, size)).collect();
    }
    let photos = if compare {
        Some(
            cams.iter()
                .map(|c| c.load_image())
                .collect::<Result<Vec<_>, _>>()?,
        )
    } else {
        None
    };
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create", a.out.display()))?;
    let source = lfm::client::loader::open(&a.archive, a.stream, a.rate)?;
    let mut gpu = Headless::new()?;
    eprintln!("lfm render: {}", gpu.ctx.describe());
    let limits = gpu.ctx.device.limits();
    let updates = feed::spawn(source, a.terms, gpu.ctx.device.clone(), limits, || {});
    let start = Instant::now();
    let (mut declared, mut total) = (0usize, 0u64);
    let mut rows: Vec<(usize, f64, u64)> = Vec::new();
    let mut rendered_k: Option<usize> = None;
    let mut failure = None;
    let mut have_geometry = false;
    let mut complete = 0usize;
    let mut last_bytes = 0u64;
    let mut render_at = |gpu: &mut Headless,
                         cams: &[Camera],
                         k: usize,
                         (declared, total): (usize, u64),
                         bytes: u64,
                         suffix: bool|
     -> Result<()> {
        let t = Instant::now();
        let mut sse = Sse::default();
        for (i, cam) in cams.iter().enumerate() {
            let img = gpu.render(cam, k)?;
            if let Some(p) = &photos {
                image_sse(&img, &p[i], &mut sse);
            }
            let png = lfm::png::rendered_png(cam.width, cam.height, &img)?;
            let name = if suffix {
                format!("{}-k{k}.png", cam.name)
            } else {
                format!("{}.png", cam.name)
            };
            lfm::fsio::write_atomic(&a.out.join(name), &png)?;
        }
        println!(
            "term {k}/{declared}: {bytes} of {total} bytes at {:.2} s; rendered {} views in {:.0} ms{}",
            start.elapsed().as_secs_f64(),
            cams.len(),
            t.elapsed().as_secs_f64() * 1e3,
            if photos.is_some() {
                format!(", image PSNR {:.2} dB", sse.psnr())
            } else {
                String::new()
            }
        );
        if photos.is_some() {
            rows.push((k, sse.psnr(), bytes));
        }
        Ok(())
    };
    for u in updates {
        match u {
            Update::Head { terms, bytes } => {
                declared = terms;
                total = bytes;
            }
            Update::Geometry {
                data,
                bounds,
                bytes,
                up,
                default_view,
            } => {
                gpu.set_geometry(&data, bounds)?;
                have_geometry = true;
                if let Some(n) = a.orbit {
                    cams = orbit_cameras(
                        &Opening {
                            up,
                            view: default_view,
                            bounds,
                        },
                        n,
                        a.size.unwrap_or((512, 512)),
                    );
                }
                // The coarse level is the first picture: K = 0.
                if a.every_term && data.coarse {
                    render_at(&mut gpu, &cams, 0, (declared, total), bytes, true)?;
                }
            }
            Update::Term { k, uploads, bytes } => {
                for up in &uploads {
                    gpu.upload(up)?;
                }
                complete = k;
                last_bytes = bytes;
                if a.every_term {
                    render_at(&mut gpu, &cams, k, (declared, total), bytes, true)?;
                    rendered_k = Some(k);
                }
            }
            Update::Status(LoadStatus::Resumed { from, why }) => {
                eprintln!("lfm render: resumed at byte {from}: {why}")
            }
            Update::Status(LoadStatus::Failed(why)) => failure = Some(why),
            Update::Status(LoadStatus::Done { bytes }) => last_bytes = last_bytes.max(bytes),
        }
    }
    if !have_geometry {
        bail!(
            "{}: {}",
            a.archive,
            failure.unwrap_or_else(|| "no geometry".into())
        );
    }
    if !a.every_term || rendered_k.is_none() {
        // The final render: K terms (or all that arrived), K = 0 showing the
        // geometry alone.
        let k = a.terms.map_or(complete, |t| t.min(complete));
        render_at(
            &mut gpu,
            &cams,
            k,
            (declared, total),
            last_bytes,
            a.every_term,
        )?;
    }
    if photos.is_some() {
        let mut csv = String::from("k,image_psnr_db,bytes\n");
        for (k, p, b) in &rows {
            csv.push_str(&format!("{k},{p:.4},{b}\n"));
        }
        lfm::fsio::write_atomic(&a.out.join("psnr.csv"), csv.as_bytes())?;
    }
    if let Some(why) = failure {
        bail!(
            "{}: {why}; rendered with the {complete} complete terms",
            a.archive
        );
    }
    Ok(())
}
