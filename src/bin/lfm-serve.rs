//! `lfm-serve DIR`: serves a folder of lfm archives over HTTP.

use anyhow::Result;
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;

/// Serve a folder of lfm archives: a listing, manifests, raw files with byte
/// ranges and progressive term streams.
#[derive(Parser)]
#[command(
    version,
    after_help = "Routes:\n  GET /api/archives                          listing (JSON)\n  GET /api/archives/NAME                     manifest (JSON)\n  GET /api/archives/NAME/stream?terms=K&rate=BYTES_PER_SEC\n                                             archive prefix through term K, flushed per chunk\n  GET|HEAD /archives/NAME.lfm                the file, with Range, ETag, If-None-Match, If-Range\n  GET /                                      viewer\n  GET /healthz                               liveness\n\nLogging: RUST_LOG sets the filter (default info), e.g. RUST_LOG=debug or\nRUST_LOG=warn for errors only. At info each response logs its status and\nlatency inside a span with its request id (also sent as x-request-id).\nSIGTERM or Ctrl-C stops accepting, lets responses in flight finish for the\ngrace period, then exits."
)]
struct Cli {
    /// The folder of `.lfm` archives (not searched recursively).
    dir: PathBuf,
    /// Address to listen on; port 0 picks a free one.
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: String,
    /// Seconds to produce a response's headers before answering 408.
    #[arg(long, default_value_t = 30)]
    request_timeout: u64,
    /// Seconds a connection may wait on a read or write without progress.
    #[arg(long, default_value_t = 60)]
    stall_timeout: u64,
    /// Seconds responses in flight may go on after SIGTERM or Ctrl-C.
    #[arg(long, default_value_t = 5)]
    shutdown_grace: u64,
    /// MiB of recently read archive bytes kept in memory (0: none).
    #[arg(long, default_value_t = 32)]
    cache_mib: u64,
    /// Event-loop threads, each serving the connections it accepts
    /// (0: one per core).
    #[arg(long, default_value_t = 0)]
    workers: usize,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    lfm::serve::init_tracing();
    let config = lfm::serve::Config {
        dir: cli.dir.clone(),
        addr: cli.addr,
        request_timeout: Duration::from_secs(cli.request_timeout),
        stall_timeout: Duration::from_secs(cli.stall_timeout),
        shutdown_grace: Duration::from_secs(cli.shutdown_grace),
        cache_bytes: cli.cache_mib << 20,
        workers: cli.workers,
    };
    lfm::serve::run(config, |url| {
        println!("lfm-serve: {} at {url}", cli.dir.display());
    })?;
    Ok(())
}
