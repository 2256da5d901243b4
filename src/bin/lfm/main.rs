//! `lfm`: simulate, read, encode, inspect, validate, evaluate and serve
//! surface light fields. Argument parsing and wiring only.

use anyhow::{Context, Result};
use clap::Parser;
use cli::{BenchCommand, CaptureCommand, Cli, Command, EncodeArgs};
use lfm::capture::{Capture, CaptureInfo};
use lfm::simulate::{self, DEMO_SCENE, Scene};
use std::io::Write;
use std::path::{Path, PathBuf};

#[cfg(feature = "gpu")]
mod bench_render;
mod cli;
mod encode_args;
#[cfg(feature = "gpu")]
mod hud;
#[cfg(feature = "gpu")]
mod orbit;
#[cfg(feature = "gpu")]
mod render_cmd;
#[cfg(feature = "gpu")]
mod view;

/// mimalloc rather than glibc's allocator: an encode frees millions of
/// small blocks (a batch's samples) and then allocates others (the join's
/// factors); glibc keeps the freed heap, spread over its per-thread
/// arenas, so `--max-memory` was exceeded by what it held back (measured
/// in docs/performance.md), while mimalloc hands freed pages back.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    purge_promptly_under_a_budget();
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

/// mimalloc hands pages freed by the program back to the system a second
/// after they are freed (its `purge_delay`), which a small `--max-memory`
/// cannot afford: the batches and the writer free and allocate tens of
/// megabytes a second, and on the teapot at an 81 MiB budget the process
/// held 113 MiB where it used 60 (docs/performance.md). mimalloc reads its
/// options when the process loads, so a command given a budget below
/// [`PROMPT_PURGE_BELOW`] replaces itself (exec: the same process id) with
/// one that purges after 3 ms. Above it the 10 % a budget allows is more
/// than the deferred purge holds (some 20 MiB on blob-50k at 2 GiB), and
/// the default keeps the encode faster (blob-50k at 2G: 84 s against 97 s).
fn purge_promptly_under_a_budget() {
    use std::os::unix::process::CommandExt;
    const VAR: &str = "MIMALLOC_PURGE_DELAY";
    if std::env::var_os(VAR).is_some() {
        return;
    }
    let mut args = std::env::args_os();
    let arg0 = args.next().unwrap_or_default();
    let rest: Vec<_> = args.collect();
    let texts: Vec<String> = rest
        .iter()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    let budget = texts.iter().enumerate().find_map(|(i, a)| {
        let value = match a.strip_prefix("--max-memory") {
            Some("") => texts.get(i + 1).map(String::as_str),
            Some(v) => v.strip_prefix('='),
            None => None,
        };
        value.and_then(|v| parse_size(v).ok())
    });
    if budget.is_none_or(|b| b >= PROMPT_PURGE_BELOW) {
        return;
    }
    if let Ok(exe) = std::env::current_exe() {
        // Returns only when the exec fails: then go on with the default.
        let _ = std::process::Command::new(exe)
            .arg0(arg0)
            .args(rest)
            .env(VAR, "3")
            .exec();
    }
}

/// The budget below which `lfm` purges freed pages promptly.
const PROMPT_PURGE_BELOW: u64 = 1 << 30;

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Demo {
            out,
            verbose,
            no_serve,
            addr,
        } => run_demo(&out, verbose, no_serve, &addr),
        Command::Inspect {
            archive,
            json,
            no_verify,
        } => run_inspect(&archive, json, no_verify),
        Command::Validate { archive, json } => run_validate(&archive, json),
        Command::Eval {
            archive,
            capture,
            terms,
            json,
        } => run_eval(&archive, &capture, terms, json),
        #[cfg(feature = "gpu")]
        Command::Render {
            archive,
            cameras,
            orbit,
            out,
            terms,
            every_term,
            size,
            stream,
            rate,
        } => render_cmd::run(render_cmd::RenderArgs {
            archive,
            cameras,
            orbit,
            out,
            terms,
            every_term,
            size,
            stream,
            rate,
        }),
        #[cfg(feature = "gpu")]
        Command::View(args) => view::run(args),
        #[cfg(feature = "gpu")]
        Command::Bench(BenchCommand::Render {
            archive,
            sizes,
            frames,
            rate,
        }) => bench_render::run(&archive, &sizes, frames, rate),
        Command::Bench(BenchCommand::Accuracy {
            capture,
            out,
            quick,
            terms_max,
            psnr_target,
        }) => run_bench_accuracy(
            &capture,
            &out,
            lfm::bench::accuracy::AccuracyOptions {
                quick,
                k_max: terms_max,
                psnr_target,
            },
        ),
        Command::Encode(a) => run_encode(&a),
        Command::Merge { dir, out, capture } => run_merge(&dir, &out, capture.as_deref()),
        Command::Simulate(a) => run_simulate(a.scene.as_deref(), &a.out, a.verbose, a.force),
        Command::Capture(CaptureCommand::Info { dir, json }) => run_capture_info(&dir, json),
        Command::Capture(CaptureCommand::Degrade(a)) => run_capture_degrade(&a),
    }
}

/// `lfm capture degrade`: a copy of a capture with real-world flaws.
fn run_capture_degrade(a: &cli::DegradeArgs) -> Result<()> {
    let capture = Capture::open(&a.dir).with_context(|| format!("reading {}", a.dir.display()))?;
    let flaws = simulate::Flaws {
        pose_error: a.pose_error.map(|pixels| simulate::PoseError {
            pixels,
            seed: a.seed,
        }),
        exposure: a.exposure.map(|spread| simulate::Exposure {
            spread,
            white_balance: a.white_balance,
            vignetting: a.vignetting,
            seed: a.seed,
        }),
        sensor_noise: a.noise_shot.map(|shot| simulate::SensorNoise {
            shot,
            read: a.noise_read,
            seed: a.seed,
        }),
        lens: match a.lens.as_deref() {
            None => None,
            Some(k) if k.len() == 4 || k.len() == 5 => Some(lfm::model::Distortion {
                k1: k[0],
                k2: k[1],
                p1: k[2],
                p2: k[3],
                k3: k.get(4).copied().unwrap_or(0.0),
            }),
            Some(k) => anyhow::bail!("--lens takes k1,k2,p1,p2[,k3]: got {} numbers", k.len()),
        },
        mesh_error: (a.mesh_keep.is_some() || a.mesh_displace.is_some()).then(|| {
            simulate::MeshError {
                keep: a.mesh_keep.unwrap_or(1.0),
                displace: a.mesh_displace.unwrap_or(0.0),
                seed: a.seed,
            }
        }),
    };
    flaws.check().map_err(anyhow::Error::msg)?;
    let report = simulate::degrade_capture(&capture, &a.out, &flaws, a.force)?;
    println!("wrote {}", a.out.display());
    print!("{report}");
    Ok(())
}

/// `lfm demo`: simulate, encode with the report, write, evaluate, serve.
fn run_demo(out: &Path, verbose: bool, no_serve: bool, addr: &str) -> Result<()> {
    eprintln!(
        "lfm demo: simulating the built-in demo capture into {}",
        out.display()
    );
    run_simulate(None, out, verbose, true)?;
    let capture = Capture::open(out).with_context(|| format!("reading back {}", out.display()))?;
    println!("{}\n", CaptureInfo::new(&capture));
    let opts = lfm::encode::Options {
        progress: true,
        ..Default::default()
    };
    eprintln!(
        "lfm demo: encoding (edge partition, uniform K = 1..{})",
        opts.terms.k
    );
    let enc = lfm::encode::encode(&capture, &opts)?;
    warn_partial(out, enc.report.seen_area_share);
    let report = lfm::bench::report(&capture, &enc, &opts)?;
    println!("{report}\n");
    let archive = out.join("demo.lfm");
    let maps = lfm::archive::ModelSource::new(&enc.model);
    write_archive(&archive, &capture, &maps, "uniform", opts.quantum())?;
    run_eval(&archive.display().to_string(), out, None, false)?;
    if no_serve {
        return Ok(());
    }
    serve_folder(out, addr)
}

/// `lfm inspect`: a file or a URL.
fn run_inspect(archive: &str, json: bool, no_verify: bool) -> Result<()> {
    let ins = if is_url(archive) {
        lfm::client::http::inspect_url(archive, !no_verify)?
    } else {
        let bytes = read_archive_bytes(Path::new(archive))?;
        lfm::archive::inspect_bytes(&bytes, !no_verify).with_context(|| archive.to_string())?
    };
    emit(json, &ins)?;
    Ok(())
}

/// `lfm validate`: every violation on a line, the outcome as the exit status.
fn run_validate(archive: &str, json: bool) -> Result<()> {
    let bytes = if is_url(archive) {
        lfm::client::http::fetch_url(archive)?
    } else {
        read_archive_bytes(Path::new(archive))?
    };
    let report = lfm::archive::validate(&bytes);
    let outcome = report.outcome();
    let mut stdout = std::io::stdout().lock();
    if json {
        let v = serde_json::json!({
            "outcome": outcome,
            "valid": outcome != lfm::archive::Outcome::Invalid,
            "complete": outcome == lfm::archive::Outcome::Valid,
            "violations": report.violations,
            "notes": report.notes,
            "bytes": report.bytes,
            "declared_bytes": report.declared_bytes,
            "complete_terms": report.complete_terms,
            "declared_terms": report.declared_terms,
        });
        serde_json::to_writer_pretty(&mut stdout, &v)?;
        writeln!(stdout)?;
    } else {
        for v in &report.violations {
            writeln!(stdout, "{archive}: {v}")?;
        }
        for n in &report.notes {
            writeln!(stdout, "{archive}: note: {n}")?;
        }
        match outcome {
            lfm::archive::Outcome::Valid => writeln!(stdout, "{archive}: valid")?,
            lfm::archive::Outcome::Prefix => writeln!(
                stdout,
                "{archive}: valid prefix: {} of {} terms, {} of {} bytes",
                report.complete_terms, report.declared_terms, report.bytes, report.declared_bytes
            )?,
            lfm::archive::Outcome::Invalid => {}
        }
    }
    drop(stdout);
    if outcome != lfm::archive::Outcome::Valid {
        std::process::exit(outcome.exit_code());
    }
    Ok(())
}

/// `lfm bench accuracy`: the variants and baselines, written into `out`.
fn run_bench_accuracy(
    capture: &Path,
    out: &Path,
    a: lfm::bench::accuracy::AccuracyOptions,
) -> Result<()> {
    let cap = Capture::open(capture)?;
    let base = lfm::encode::Options {
        progress: true,
        ..Default::default()
    };
    let (acc, images) = lfm::bench::accuracy::run(&cap, &base, &a)?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    lfm::fsio::write_atomic(&out.join("report.md"), acc.markdown().as_bytes())?;
    lfm::fsio::write_atomic(&out.join("results.csv"), acc.csv().as_bytes())?;
    lfm::fsio::write_atomic(
        &out.join("results.json"),
        serde_json::to_string_pretty(&acc)?.as_bytes(),
    )?;
    for (name, png) in images {
        lfm::fsio::write_atomic(&out.join(name), &png)?;
    }
    println!("{}", acc.markdown());
    Ok(())
}

/// The capture with its mesh fitted to the masks where it lies off them,
/// said on stderr.
fn fitted(capture: Capture, opts: &lfm::encode::Options) -> Result<Capture> {
    let t0 = std::time::Instant::now();
    let (capture, fit) = lfm::encode::with_fitted_mesh(capture, opts)?;
    if let Some(f) = fit {
        eprintln!(
            "lfm: the mesh's outline lay {:.2} px off the masks: fitted to {:.2} px ({} → {} triangles, {} subdivision{}, vertices moved {:.2} % of the radius RMS, {} photos, {:.1} s; --no-fit-mesh keeps it)",
            f.before_px,
            f.after_px,
            f.triangles_before,
            f.mesh.triangles.len(),
            f.subdivisions,
            if f.subdivisions == 1 { "" } else { "s" },
            100.0 * f.moved,
            f.photos,
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(capture)
}

/// `lfm encode`: the archive, the renders and the report, as asked.
fn run_encode(a: &EncodeArgs) -> Result<()> {
    let mut opts = a.enc.to_options();
    // Only the report shows them.
    opts.factor.approximation_errors = a.report || a.json;
    let capture = Capture::open(&a.capture)?;
    let asked = a.max_memory.as_deref().map(parse_size).transpose()?;
    if let (Some(b), None, false) = (asked, &a.shard, a.survey) {
        refuse_bounded_reports(a)?;
        // The mesh fit decodes photos too: on the encode's threads.
        let threads = lfm::encode::sampling_threads(&capture, b);
        return lfm::encode::on_threads(threads, || {
            encode_within(a, &fitted(capture, &opts)?, &opts, b)
        })?;
    }
    let capture = fitted(capture, &opts)?;
    if let Some(spec) = &a.shard {
        return run_shard(a, &capture, &opts, spec);
    }
    if a.survey {
        let Some(dir) = &a.out else {
            anyhow::bail!("--survey needs -o DIR, the folder the shards' part files go to");
        };
        let mut o = opts.clone();
        o.factor.approximation_errors = false;
        let path = lfm::encode::write_survey(dir, &capture, &o)?;
        eprintln!("wrote {}", path.display());
        return Ok(());
    }
    let budget = match asked {
        Some(b) => Some(b),
        None => default_budget(&capture, &opts)?,
    };
    if let Some(b) = budget {
        refuse_bounded_reports(a)?;
        return encode_within(a, &capture, &opts, b);
    }
    let enc = lfm::encode::encode(&capture, &opts)?;
    warn_partial(&a.capture, enc.report.seen_area_share);
    if let Some(out) = &a.out {
        write_archive(
            out,
            &capture,
            &lfm::archive::ModelSource::new(&enc.model),
            &opts.terms.rule.to_string(),
            opts.quantum(),
        )?;
    }
    if let Some(dir) = &a.renders {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        for (name, png) in lfm::bench::render_test_views(&capture, &enc)? {
            lfm::fsio::write_atomic(&dir.join(name), &png)?;
        }
    }
    if a.report || a.json {
        emit(a.json, &lfm::bench::report(&capture, &enc, &opts)?)?;
    }
    Ok(())
}

/// `lfm encode --shard I/N -o DIR`: one part file. The header keeps the
/// command line and the capture's path, so `lfm merge` knows the options.
fn run_shard(
    a: &EncodeArgs,
    capture: &Capture,
    opts: &lfm::encode::Options,
    spec: &str,
) -> Result<()> {
    let (i, n) = spec
        .split_once('/')
        .and_then(|(i, n)| {
            Some((
                i.trim().parse::<usize>().ok()?,
                n.trim().parse::<usize>().ok()?,
            ))
        })
        .filter(|&(i, n)| n >= 1 && i < n)
        .with_context(|| format!("--shard {spec:?}: expected I/N with 0 ≤ I < N, e.g. 0/4"))?;
    if a.report || a.json || a.renders.is_some() || a.max_memory.is_some() {
        anyhow::bail!(
            "--shard writes a part file only: --report, --json, --renders and --max-memory do not apply"
        );
    }
    let Some(dir) = &a.out else {
        anyhow::bail!("--shard needs -o DIR, the folder the part files go to");
    };
    let root = std::fs::canonicalize(&a.capture)
        .with_context(|| format!("{}: cannot resolve", a.capture.display()))?;
    let extra = serde_json::json!({
        "capture": root,
        "args": std::env::args().skip(1).collect::<Vec<_>>(),
    });
    let mut o = opts.clone();
    o.factor.approximation_errors = false;
    let shard = lfm::encode::encode_shard(capture, &o, i, n, Some(dir), extra)?;
    let path = lfm::encode::write_part(dir, &shard)?;
    eprintln!(
        "wrote {} (elements {}..{} of {})",
        path.display(),
        shard.header.elements[0],
        shard.header.elements[1],
        shard.header.element_count
    );
    Ok(())
}

/// `lfm merge DIR -o ARCHIVE`.
fn run_merge(dir: &Path, out: &Path, capture: Option<&Path>) -> Result<()> {
    let first = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("part-") && n.ends_with(".lfmpart"))
        })
        .min()
        .with_context(|| format!("{}: no part files (part-*-of-*.lfmpart)", dir.display()))?;
    let header = lfm::encode::read_header(&first)?;
    let args: Vec<String> = serde_json::from_value(header.extra["args"].clone())
        .with_context(|| format!("{}: the header has no encode command line", first.display()))?;
    let recorded: PathBuf = serde_json::from_value(header.extra["capture"].clone())
        .with_context(|| format!("{}: the header names no capture", first.display()))?;
    let parsed =
        Cli::try_parse_from(std::iter::once("lfm".to_string()).chain(args)).with_context(|| {
            format!(
                "{}: the recorded command line does not parse",
                first.display()
            )
        })?;
    let Command::Encode(enc) = parsed.command else {
        anyhow::bail!("{}: the recorded command is not an encode", first.display());
    };
    let mut opts = enc.enc.to_options();
    opts.factor.approximation_errors = false;
    let root = capture.map_or(recorded, Path::to_path_buf);
    let capture = fitted(Capture::open(&root)?, &opts)?;
    let merged = lfm::encode::merge(&capture, &opts, dir)?;
    write_archive(
        out,
        &capture,
        &merged.maps,
        &opts.terms.rule.to_string(),
        opts.quantum(),
    )?;
    Ok(())
}

/// "2G", "500M", "100MB", "1.5GiB" or bytes: powers of 1024, as Slurm's
/// `--mem` reads them.
fn parse_size(s: &str) -> Result<u64> {
    let t = s.trim();
    let lower = t.to_ascii_lowercase();
    let digits = lower.trim_end_matches(|c: char| c.is_ascii_alphabetic());
    let unit = &lower[digits.len()..];
    let scale: f64 = match unit {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024f64.powi(2),
        "g" | "gb" | "gib" => 1024f64.powi(3),
        "t" | "tb" | "tib" => 1024f64.powi(4),
        _ => anyhow::bail!("--max-memory {t:?}: unknown unit {unit:?} (use K, M, G or T)"),
    };
    let v: f64 = digits
        .trim()
        .parse()
        .ok()
        .filter(|v: &f64| v.is_finite() && *v > 0.0)
        .with_context(|| format!("--max-memory {t:?}: expected a positive size such as 2G"))?;
    Ok((v * scale) as u64)
}

/// GPU bytes per term slot, as "2.70, 2.81, 1.63" (MB).
fn per_term_mb(bytes: &[u64]) -> String {
    if bytes.is_empty() {
        return "none".into();
    }
    let v: Vec<String> = bytes
        .iter()
        .map(|&b| format!("{:.2}", b as f64 / 1e6))
        .collect();
    v.join(", ")
}

fn show_size(b: u64) -> String {
    format!("{:.2} GiB", b as f64 / 1024f64.powi(3))
}

/// The whole encode's outputs that a bounded one cannot give.
fn refuse_bounded_reports(a: &EncodeArgs) -> Result<()> {
    if a.report || a.json || a.renders.is_some() {
        anyhow::bail!(
            "--report, --json and --renders need the whole encode's samples; they cannot be bounded by --max-memory"
        );
    }
    Ok(())
}

/// A bounded encode (`--max-memory`, or the default bound) and its
/// writing, on the current thread pool.
fn encode_within(
    a: &EncodeArgs,
    capture: &Capture,
    opts: &lfm::encode::Options,
    budget: u64,
) -> Result<()> {
    let t0 = std::time::Instant::now();
    let (enc, bounded) = lfm::encode::encode_bounded(capture, opts, budget)?;
    let t = &enc.report.timings;
    let batches = bounded.batches;
    let threads = |n: usize| format!("{n} thread{}", if n == 1 { "" } else { "s" });
    eprintln!(
        "lfm: encoded in {batches} batch{} within {}, sampling on {} ({:.1} s: setup {:.1}, survey {:.1}, view resampling {:.1}, factoring {:.1})",
        if batches == 1 { "" } else { "es" },
        show_size(budget),
        threads(bounded.sample_threads),
        t0.elapsed().as_secs_f64(),
        t.setup.as_secs_f64(),
        t.visibility.as_secs_f64(),
        t.view_resampling.as_secs_f64(),
        t.factoring.as_secs_f64(),
    );
    warn_partial(&a.capture, enc.report.seen_area_share);
    if let Some(out) = &a.out {
        let t1 = std::time::Instant::now();
        let rule = opts.terms.rule.to_string();
        // Compressing on the threads whose zstd contexts the budget holds.
        lfm::encode::on_threads(bounded.writer_threads, || {
            write_archive(out, capture, &enc.maps, &rule, opts.quantum())
        })??;
        eprintln!(
            "lfm: writing took {:.1} s on {}",
            t1.elapsed().as_secs_f64(),
            threads(bounded.writer_threads)
        );
    }
    Ok(())
}

/// The bound an encode without --max-memory gets: none when its samples
/// fit 80 % of the available memory (or it is not known), else that.
fn default_budget(capture: &Capture, opts: &lfm::encode::Options) -> Result<Option<u64>> {
    let Some(avail) = available_memory() else {
        return Ok(None);
    };
    let room = avail / 10 * 8;
    let need = lfm::encode::whole_encode_bytes(capture, opts)?;
    if need <= room {
        return Ok(None);
    }
    eprintln!(
        "lfm: the samples would take about {} of the {} available: encoding in batches within {} (set --max-memory to choose)",
        show_size(need),
        show_size(avail),
        show_size(room)
    );
    Ok(Some(room))
}

/// MemAvailable from /proc/meminfo (Linux), in bytes.
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// `lfm capture info`, with a warning when the masks miss most of the mesh.
fn run_capture_info(dir: &Path, json: bool) -> Result<()> {
    let capture = Capture::open(dir)?;
    let info = CaptureInfo::with_coverage(&capture)?;
    if info
        .mask_coverage
        .is_some_and(|c| c < lfm::encode::SEEN_SHARE_WARNING)
    {
        eprintln!(
            "lfm: warning: {}: the masks cover only {:.1}% of the mesh's surface: empty masks or a misregistered mesh",
            dir.display(),
            100.0 * info.mask_coverage.unwrap_or(0.0)
        );
    }
    // What the encoder will fight: its sampling stage, summarised.
    let flaws = lfm::encode::diagnose(&capture);
    if json {
        let mut v = serde_json::to_value(&info)?;
        if let serde_json::Value::Object(m) = &mut v {
            m.insert(
                "flaws".into(),
                match &flaws {
                    Ok(d) => serde_json::to_value(d)?,
                    Err(e) => serde_json::json!({ "error": e.to_string() }),
                },
            );
        }
        let mut stdout = std::io::stdout().lock();
        serde_json::to_writer_pretty(&mut stdout, &v)?;
        writeln!(stdout)?;
    } else {
        emit(false, &info)?;
        match &flaws {
            Ok(d) => println!("{d}"),
            Err(e) => println!("flaws: not measured ({e})"),
        }
    }
    Ok(())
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

/// Prints a result as pretty JSON or as its table (`Display`), one trailing newline either way.
fn emit<T: serde::Serialize + std::fmt::Display>(json: bool, value: &T) -> Result<()> {
    let mut stdout = std::io::stdout().lock();
    if json {
        serde_json::to_writer_pretty(&mut stdout, value)?;
        writeln!(stdout)?;
    } else {
        let text = value.to_string();
        write!(stdout, "{text}")?;
        if !text.ends_with('\n') {
            writeln!(stdout)?;
        }
    }
    Ok(())
}

fn read_archive_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))
}

fn write_archive(
    out: &Path,
    capture: &Capture,
    maps: &dyn lfm::archive::MapSource,
    rule: &str,
    quantum: f32,
) -> Result<()> {
    let first = capture.train.first();
    let orientation = lfm::capture::orientation(capture);
    let info = lfm::archive::WriteInfo {
        quantum,
        terms_rule: rule.to_string(),
        capture: lfm::archive::CaptureSummary {
            triangles: capture.mesh.triangles.len() as u64,
            vertices: capture.mesh.positions.len() as u64,
            train_views: capture.train.len() as u64,
            test_views: capture.test.len() as u64,
            image_width: first.map(|c| c.width).unwrap_or(0),
            image_height: first.map(|c| c.height).unwrap_or(0),
        },
        photo_bytes: capture
            .train
            .iter()
            .map(|c| c.width as u64 * c.height as u64 * 3)
            .sum(),
        up: orientation.as_ref().map(|o| o.up.as_vec3().to_array()),
        default_view: orientation
            .as_ref()
            .map(|o| lfm::archive::DefaultView::of(&capture.train[o.camera], o.centre)),
        poster: None,
    };
    let t0 = std::time::Instant::now();
    let poster = lfm::render::poster::poster(
        maps,
        info.default_view.as_ref(),
        (info.capture.image_width, info.capture.image_height),
    )?;
    eprintln!(
        "poster: {}x{} from {}, {} bytes, {:.2} s",
        poster.width,
        poster.height,
        poster.camera,
        poster.bytes().map(|b| b.len()).unwrap_or(0),
        t0.elapsed().as_secs_f64()
    );
    let info = lfm::archive::WriteInfo {
        poster: Some(poster),
        ..info
    };
    let toc = lfm::archive::write_source(out, maps, &info)?;
    let bytes = toc.last().map(|e| e.end()).unwrap_or(0);
    eprintln!(
        "wrote {} ({bytes} bytes, {} chunks)",
        out.display(),
        toc.len()
    );
    Ok(())
}

/// Warns when the photos see less of the surface than a capture around an
/// object does (see `SEEN_SHARE_WARNING`).
fn warn_partial(capture: &Path, share: f64) {
    if share < lfm::encode::SEEN_SHARE_WARNING {
        eprintln!(
            "lfm: warning: {}: the training photos see only {:.1}% of the mesh's surface (by area); \
             the rest renders black: check the alpha masks and the mesh's registration",
            capture.display(),
            100.0 * share
        );
    }
}

fn is_url(s: &str) -> bool {
    lfm::client::http::is_url(s)
}

/// Serves `dir` with lfm-serve's router until Ctrl-C or SIGTERM.
fn serve_folder(dir: &Path, addr: &str) -> Result<()> {
    let config = lfm::serve::Config {
        dir: dir.to_path_buf(),
        addr: addr.to_string(),
        ..Default::default()
    };
    lfm::serve::init_tracing();
    lfm::serve::run(config, |url| {
        use lfm::routes;
        println!("serving {} at {url}  (Ctrl-C stops)", dir.display());
        let base = url.trim_end_matches('/');
        let (list, file, stream) = (routes::LIST, routes::file("demo"), routes::stream("demo"));
        println!("  {base}{list}   {base}{file}   {base}{stream}?terms=2&rate=2000000");
        println!("  open it in the viewer: lfm view {base}{file}   (or add --stream --rate 2000000)");
        println!("  or in a browser: {url}?archive=demo   (throttled: {url}?archive=demo&stream=1&rate=2000000)");
    })
    .context("serving the demo folder (--addr picks another address, --no-serve skips serving)")?;
    Ok(())
}

fn run_eval(archive: &str, capture_dir: &Path, terms: Option<usize>, json: bool) -> Result<()> {
    let capture = Capture::open(capture_dir)?;
    let (asm, status) = if is_url(archive) {
        let (asm, status, fetched) = lfm::client::http::read_url(archive, terms)?;
        eprintln!("{archive}: fetched {fetched} bytes");
        (asm, status)
    } else {
        lfm::archive::read_file(Path::new(archive), terms)?
    };
    if asm.header().is_none() {
        let why = status
            .stopped
            .unwrap_or_else(|| "no archive header in the bytes read".into());
        anyhow::bail!("{archive}: {why}");
    }
    if let Some(why) = &status.stopped {
        eprintln!(
            "{archive}: {why}; evaluating the {} complete terms",
            status.complete_terms
        );
    }
    let k = status.complete_terms;
    // A K = 0 row for the coarse level, or without a complete term for the
    // geometry alone (background), which is still a figure for a geometry-only prefix.
    let ks: Vec<usize> = if k == 0 || !asm.coarse().is_empty() {
        (0..=k).collect()
    } else {
        (1..=k).collect()
    };
    let rows: Vec<(usize, u64)> = match asm.header() {
        Some(h) => ks
            .iter()
            .map(|&t| (t, lfm::archive::format::prefix_end(h, asm.toc(), Some(t))))
            .collect(),
        None => Vec::new(),
    };
    let manifest = asm.manifest().cloned();
    let model = asm
        .into_model()
        .with_context(|| format!("{archive}: no geometry in the readable part"))?;
    let report = lfm::eval::eval_model(&capture, &model, &rows, manifest.as_ref())?;
    emit(json, &report)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `lfm encode` with no options encodes with the library's defaults:
    /// the two cannot drift apart.
    #[test]
    fn encode_defaults_are_the_library_defaults() {
        let Ok(Cli {
            command: Command::Encode(a),
        }) = Cli::try_parse_from(["lfm", "encode", "capture"])
        else {
            panic!("lfm encode capture does not parse");
        };
        let got = a.enc.to_options();
        let want = lfm::encode::Options::default();
        assert_eq!(
            lfm::encode::Options {
                progress: want.progress,
                ..got
            },
            want
        );
    }
}
