//! Running the server: tracing, binding, one event loop per core, graceful
//! shutdown on SIGTERM or Ctrl-C.

use super::error::ServeError;
use super::router::router;
use super::{Config, conn};

/// Logs to stderr, filtered by `RUST_LOG` (default `info`).
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}

/// Binds `config.addr` and serves until SIGTERM or Ctrl-C; `on_ready` gets
/// the base URL once listening. Blocks the calling thread.
///
/// Each of `config.workers` threads (default: one per core) runs its own
/// single-threaded event loop that accepts from the one listening socket
/// and keeps each connection it accepted, as nginx's workers do: on the
/// work-stealing runtime, the hand-offs between its workers (wake-ups
/// across cores, atomics on every task) cost about 3 µs of user time per
/// cached 64 KiB range, a sixth of it; a connection never moves here. The
/// archives, their cache and the router are shared by all.
pub fn run(config: Config, on_ready: impl FnOnce(&str)) -> Result<(), ServeError> {
    let bind = |source| ServeError::Bind {
        addr: config.addr.clone(),
        source,
    };
    // One socket, duplicated into each loop (not SO_REUSEPORT: that would
    // let a second server on the same port start silently and share it).
    let listener = std::net::TcpListener::bind(&config.addr).map_err(bind)?;
    listener.set_nonblocking(true).map_err(bind)?;
    let addr = listener.local_addr().map_err(bind)?;
    let app = router(&config.dir, &config)?;
    let workers = match config.workers {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let mut loops = Vec::with_capacity(workers);
    for _ in 0..workers {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let l = {
            let _in = rt.enter();
            tokio::net::TcpListener::from_std(listener.try_clone()?)?
        };
        loops.push((rt, l));
    }
    drop(listener);
    on_ready(&format!("http://{addr}/"));
    tracing::info!(%addr, dir = %config.dir.display(), workers, "listening");

    // The signal is awaited on the calling thread's loop; every loop stops
    // when it is sent, or when that loop ends for any reason (the sender
    // is then dropped, which ends the others' wait too).
    let (tx, rx) = tokio::sync::watch::channel(false);
    let stop = move || {
        let mut rx = rx.clone();
        async move {
            let _ = rx.wait_for(|&v| v).await;
        }
    };
    let (main_rt, main_l) = loops.remove(0);
    let mut threads = Vec::with_capacity(loops.len());
    for (i, (rt, l)) in loops.into_iter().enumerate() {
        let (app, config, stop) = (app.clone(), config.clone(), stop());
        let t = std::thread::Builder::new()
            .name(format!("lfm-serve-{}", i + 1))
            .spawn(move || rt.block_on(serve_app(l, app, &config, stop)))?;
        threads.push(t);
    }
    let main = main_rt.block_on(async {
        let signal = tokio::spawn(async move {
            shutdown_signal().await;
            tracing::info!("shutting down");
            let _ = tx.send(true);
        });
        let r = serve_app(main_l, app, &config, stop()).await;
        signal.abort();
        r
    });
    let mut result = main;
    for t in threads {
        let r = t
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("a server thread panicked").into()));
        if result.is_ok() {
            result = r;
        }
    }
    result
}

/// Serves on `listener` until `shutdown` completes; responses in flight then
/// get `config.shutdown_grace` to finish before they are dropped.
pub async fn serve(
    listener: tokio::net::TcpListener,
    config: &Config,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let app = router(&config.dir, config)?;
    let shutdown = async move {
        shutdown.await;
        tracing::info!("shutting down");
    };
    serve_app(listener, app, config, shutdown).await
}

async fn serve_app(
    listener: tokio::net::TcpListener,
    app: super::App,
    config: &Config,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let mut listener = conn::StallListener::new(listener, config.stall_timeout);
    let mut http = hyper::server::conn::http1::Builder::new();
    // Vectored writes keep each cached block its own slice, which is what
    // lets the connection send it from the file (`serve::sendfile`). The
    // write queue keeps hyper's bound (about 400 KiB, so a whole-file GET
    // leaves in `sendfile` runs of two blocks): 2 MiB runs, as nginx sends,
    // were no faster in alternating runs (0.99-1.05x), and would raise the
    // memory a slow client can hold five times.
    http.writev(true);
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        tokio::select! {
            (io, _) = listener.accept() => {
                let service = hyper_util::service::TowerToHyperService::new(app.clone());
                let conn = graceful.watch(http.serve_connection(hyper_util::rt::TokioIo::new(io), service));
                tokio::spawn(async move {
                    if let Err(e) = conn.await {
                        tracing::trace!(error = %e, "connection ended with an error");
                    }
                });
            }
            _ = &mut shutdown => break,
        }
    }
    // No new connections; those open finish the response in flight (idle
    // keep-alive ones close now), for at most the grace period.
    drop(listener);
    tokio::select! {
        _ = graceful.shutdown() => {}
        _ = tokio::time::sleep(config.shutdown_grace) => {
            tracing::warn!("grace period over; dropping the responses still in flight");
        }
    }
    Ok(())
}

pub(super) async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}
