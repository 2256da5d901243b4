//! `lfm`'s command line: the commands and their arguments.

use crate::encode_args::EncodeOptions;
#[cfg(feature = "gpu")]
use crate::{render_cmd, view};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "lfm",
    version,
    about = "Edge-based non-uniform light field mapping"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Run the main job on the built-in demo scene: simulate its capture.
    Demo {
        /// Output folder.
        #[arg(short, long, default_value = "demo")]
        out: PathBuf,
        /// Print the time spent per effect.
        #[arg(short, long)]
        verbose: bool,
        /// Exit after the evaluation instead of serving the folder.
        #[arg(long)]
        no_serve: bool,
        /// Where to serve the demo's folder.
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: String,
    },
    /// Render a capture (NeRF layout) from a scene file.
    Simulate(SimulateArgs),
    /// Read captures.
    #[command(subcommand)]
    Capture(CaptureCommand),
    /// Encode a capture into surface and view maps, and report the error per term.
    Encode(EncodeArgs),
    /// Join the part files of a sharded encode (`lfm encode --shard I/N`)
    /// into the archive the whole encode writes.
    Merge {
        /// The folder of part files.
        dir: PathBuf,
        /// Write the archive here.
        #[arg(short, long)]
        out: PathBuf,
        /// The capture, where it is not at the path the shards recorded.
        #[arg(long)]
        capture: Option<PathBuf>,
    },
    /// Measure what accuracy costs: encoder variants and baselines, per K.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Show an archive's header, manifest, chunk table and bytes per term,
    /// after checking every chunk's checksum and contents.
    Inspect {
        /// The archive: a file or an http:// URL.
        archive: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Skip decoding the chunks: read only the header, TOC and manifest
        /// (for a URL, one small range instead of the whole file).
        #[arg(long)]
        no_verify: bool,
    },
    /// Check every MUST of the format spec. Exit 0: a complete valid archive;
    /// 3: a valid prefix (it ends at a chunk boundary, k of T terms); 1: a
    /// violation, one line each.
    Validate {
        /// The archive: a file or an http:// URL.
        archive: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Render an archive on the GPU, offscreen: one PNG per camera (per
    /// completed term with --every-term); with a capture, psnr.csv against
    /// its test photos, computed as `lfm eval` does.
    #[cfg(feature = "gpu")]
    Render {
        /// The archive: a file or an http:// URL (HTTP ranges, or the stream with --stream).
        archive: String,
        /// A capture folder (its test views and photos) or a transforms.json.
        #[arg(long, required_unless_present = "orbit", conflicts_with = "orbit")]
        cameras: Option<PathBuf>,
        /// Instead of cameras: N frames of a turn about the archive's up
        /// axis from its default view (orbit-000.png …; 512x512 unless --size).
        #[arg(long, value_name = "N")]
        orbit: Option<usize>,
        /// Output folder.
        #[arg(short, long)]
        out: PathBuf,
        /// Render with the first K terms (default: all).
        #[arg(long)]
        terms: Option<usize>,
        /// Render every camera after each term as it arrives (NAME-kK.png).
        #[arg(long)]
        every_term: bool,
        /// Image size WxH (default: each camera's own).
        #[arg(long, value_parser = render_cmd::parse_size)]
        size: Option<(u32, u32)>,
        /// Read lfm-serve's progressive stream instead of byte ranges.
        #[arg(long)]
        stream: bool,
        /// Bytes per second (the stream's rate=, or a throttle on ranges and files).
        #[arg(long)]
        rate: Option<u64>,
    },
    /// Open an archive in a window, refining as its terms arrive: drag to
    /// orbit, wheel to zoom, R to reset the view, Esc to quit.
    #[cfg(feature = "gpu")]
    View(view::ViewArgs),
    /// Image PSNR of a capture's test views rendered from an archive's first K terms.
    Eval {
        /// The archive: a file or an http:// URL (only the bytes the terms need are fetched).
        archive: String,
        /// The capture whose test views to compare against.
        capture: PathBuf,
        /// Largest K (default: all terms in the archive).
        #[arg(long)]
        terms: Option<usize>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
pub(crate) enum BenchCommand {
    /// Image PSNR, SSIM, approximation PSNR, bytes and time for every variant
    /// and K, beside baselines: a texture, and a lumigraph of the training
    /// photos as their files and through AVIF, WebP and JPEG (Debian's
    /// avifenc, cwebp, cjpeg) at a sweep of qualities; writes report.md,
    /// results.csv and images.
    Accuracy {
        /// The capture folder.
        capture: PathBuf,
        /// Report folder.
        #[arg(short, long)]
        out: PathBuf,
        /// Fewer variants, K <= 2, at most 4 test views.
        #[arg(long)]
        quick: bool,
        /// Largest K.
        #[arg(long, default_value_t = 6)]
        terms_max: usize,
        /// Target of the psnr=DB variant.
        #[arg(long, default_value_t = 45.0)]
        psnr_target: f64,
    },
    /// GPU frames per second per size and K beside the CPU reference
    /// renderer, and first byte to first frame and last term over a
    /// throttled read (a table; figures, not a test).
    #[cfg(feature = "gpu")]
    Render {
        /// The archive file.
        archive: PathBuf,
        /// Square image sides.
        #[arg(long, value_delimiter = ',', default_value = "512,1024")]
        sizes: Vec<u32>,
        /// Frames timed per row.
        #[arg(long, default_value_t = 30)]
        frames: usize,
        /// Bytes per second of the throttled read.
        #[arg(long, default_value_t = 4_000_000)]
        rate: u64,
    },
}

#[derive(Args)]
pub(crate) struct EncodeArgs {
    /// The capture folder.
    pub(crate) capture: PathBuf,
    /// Write the archive here (e.g. model.lfm).
    #[arg(short, long)]
    pub(crate) out: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) enc: EncodeOptions,
    /// Print the report table (image PSNR of the test views per K, and more).
    #[arg(long)]
    pub(crate) report: bool,
    /// Print the report as JSON instead of a table (implies --report).
    #[arg(long)]
    pub(crate) json: bool,
    /// Write the test views rendered from the unfactored field and at each K into this folder.
    #[arg(long)]
    pub(crate) renders: Option<PathBuf>,
    /// Encode only shard I of N (a contiguous range of elements, N ≥ 1) into
    /// a part file in the folder -o names; `lfm merge` joins them.
    #[arg(long, value_name = "I/N")]
    pub(crate) shard: Option<String>,
    /// Survey every photo once (poses, exposure, sample counts) into the
    /// folder -o names, for the shards there to use instead of each
    /// surveying them again.
    #[arg(long, conflicts_with = "shard")]
    pub(crate) survey: bool,
    /// Hold the encode's memory to about this (e.g. 2G, 500M; powers of 1024):
    /// the elements are sampled and factored in batches that fit, the photos
    /// read once per batch. The archive is the same. Without it, an encode
    /// whose samples would not fit 80 % of the machine's available memory
    /// is bounded to that.
    #[arg(long, value_name = "SIZE")]
    pub(crate) max_memory: Option<String>,
}

#[derive(Args)]
pub(crate) struct SimulateArgs {
    /// The scene file (TOML).
    #[arg(required_unless_present = "demo", conflicts_with = "demo")]
    pub(crate) scene: Option<PathBuf>,
    /// Use the built-in demo scene.
    #[arg(long)]
    pub(crate) demo: bool,
    /// Output folder; it appears only once complete.
    #[arg(short, long)]
    pub(crate) out: PathBuf,
    /// Print the time spent per effect (adds a clock read per effect and sample).
    #[arg(short, long)]
    pub(crate) verbose: bool,
    /// Replace the output folder if it exists.
    #[arg(short, long)]
    pub(crate) force: bool,
}

#[derive(Subcommand)]
pub(crate) enum CaptureCommand {
    /// Summarise a capture: mesh topology, cameras, image size, convention check.
    Info {
        /// The capture folder (NeRF transforms*.json or COLMAP text model).
        dir: PathBuf,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Write a copy of a capture with the flaws of real captures added (training
    /// photos and poses, the mesh; test views copied), to measure what they cost.
    Degrade(DegradeArgs),
}

#[derive(clap::Args)]
pub(crate) struct DegradeArgs {
    /// The capture folder.
    pub(crate) dir: PathBuf,
    /// Output folder (a NeRF capture); it appears only once complete.
    #[arg(short, long)]
    pub(crate) out: PathBuf,
    /// Perturb the written training poses: RMS image motion of the object, in pixels.
    #[arg(long)]
    pub(crate) pose_error: Option<f32>,
    /// Re-expose each training photo: standard deviation of its log gain.
    #[arg(long)]
    pub(crate) exposure: Option<f32>,
    /// Standard deviation of each channel's log gain (default: a third of --exposure).
    #[arg(long, requires = "exposure")]
    pub(crate) white_balance: Option<f32>,
    /// Share of light lost at the corners (with --exposure).
    #[arg(long, requires = "exposure", default_value_t = 0.0)]
    pub(crate) vignetting: f32,
    /// Sensor noise: shot-noise variance per unit of linear value.
    #[arg(long)]
    pub(crate) noise_shot: Option<f32>,
    /// Sensor noise: read-noise standard deviation, linear (with --noise-shot).
    #[arg(long, requires = "noise_shot", default_value_t = 0.0)]
    pub(crate) noise_read: f32,
    /// Write the mesh decimated to this share of its triangles.
    #[arg(long)]
    pub(crate) mesh_keep: Option<f32>,
    /// Move each written vertex along its normal by this share of the bounding radius (σ).
    #[arg(long)]
    pub(crate) mesh_displace: Option<f32>,
    /// Retake the training photos through an OpenCV lens: k1,k2,p1,p2[,k3] (written
    /// with them, as nerfstudio's keys).
    #[arg(long, value_delimiter = ',')]
    pub(crate) lens: Option<Vec<f64>>,
    /// Seed of every draw.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Replace the output folder if it exists.
    #[arg(short, long)]
    pub(crate) force: bool,
}
