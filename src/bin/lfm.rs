//! `lfm`: simulate, inspect and (in later stages) encode surface light fields.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use lfm::capture::{Capture, CaptureInfo};
use lfm::simulate::{self, DEMO_SCENE, Scene};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "lfm",
    version,
    about = "Edge-based non-uniform light field mapping"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the main job on the built-in demo scene: simulate its capture.
    Demo {
        /// Output folder.
        #[arg(short, long, default_value = "demo")]
        out: PathBuf,
        /// Print the time spent per effect.
        #[arg(short, long)]
        verbose: bool,
    },
    /// Render a capture (NeRF layout) from a scene file.
    Simulate(SimulateArgs),
    /// Read captures.
    #[command(subcommand)]
    Capture(CaptureCommand),
}

#[derive(Args)]
struct SimulateArgs {
    /// The scene file (TOML).
    #[arg(required_unless_present = "demo", conflicts_with = "demo")]
    scene: Option<PathBuf>,
    /// Use the built-in demo scene.
    #[arg(long)]
    demo: bool,
    /// Output folder; it appears only once complete.
    #[arg(short, long)]
    out: PathBuf,
    /// Print the time spent per effect (adds a clock read per effect and sample).
    #[arg(short, long)]
    verbose: bool,
    /// Replace the output folder if it exists.
    #[arg(short, long)]
    force: bool,
}

#[derive(Subcommand)]
enum CaptureCommand {
    /// Summarise a capture: mesh topology, cameras, image size, convention check.
    Info {
        /// The capture folder (NeRF transforms*.json or COLMAP text model).
        dir: PathBuf,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
}

fn main() {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => {}
        Err(e) => {
            // A closed pipe (`lfm ... | head`) is not an error.
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) {
                std::process::exit(0);
            }
            eprintln!("lfm: error: {e:#}");
            std::process::exit(2);
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Demo { out, verbose } => {
            eprintln!(
                "lfm demo: simulating the built-in demo capture into {}",
                out.display()
            );
            run_simulate(None, &out, verbose, true)?;
            let capture =
                Capture::open(&out).with_context(|| format!("reading back {}", out.display()))?;
            println!("{}", CaptureInfo::new(&capture));
            Ok(())
        }
        Command::Simulate(a) => run_simulate(a.scene.as_deref(), &a.out, a.verbose, a.force),
        Command::Capture(CaptureCommand::Info { dir, json }) => {
            let capture = Capture::open(&dir)?;
            let info = CaptureInfo::new(&capture);
            let mut stdout = std::io::stdout().lock();
            if json {
                serde_json::to_writer_pretty(&mut stdout, &info)?;
                writeln!(stdout)?;
            } else {
                writeln!(stdout, "{info}")?;
            }
            Ok(())
        }
    }
}

fn run_simulate(scene_path: Option<&Path>, out: &Path, verbose: bool, force: bool) -> Result<()> {
    let (text, path, dir) = match scene_path {
        Some(p) => (
            std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read the scene file", p.display()))?,
            p.to_path_buf(),
            p.parent().map(Path::to_path_buf).unwrap_or_default(),
        ),
        None => (
            DEMO_SCENE.to_string(),
            PathBuf::from("<built-in demo scene>"),
            PathBuf::from("."),
        ),
    };
    let scene = Scene::parse(&path, &text)?;
    let opts = simulate::Options {
        timed: verbose,
        force,
        progress: true,
    };
    let report = simulate::simulate(&scene, &text, &dir, out, &opts)?;
    if verbose {
        eprintln!("{report}");
    } else {
        eprintln!(
            "wrote {} train + {} test views to {} in {:.1} s",
            report.train,
            report.test,
            out.display(),
            report.wall_time.as_secs_f64()
        );
    }
    Ok(())
}
