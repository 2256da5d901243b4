//! Running the server: tracing, binding, graceful shutdown on SIGTERM or Ctrl-C.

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
/// the base URL once listening.
pub async fn run(config: Config, on_ready: impl FnOnce(&str)) -> Result<(), ServeError> {
    let bind = |source| ServeError::Bind {
        addr: config.addr.clone(),
        source,
    };
    let listener = tokio::net::TcpListener::bind(&config.addr)
        .await
        .map_err(bind)?;
    let addr = listener.local_addr().map_err(bind)?;
    on_ready(&format!("http://{addr}/"));
    tracing::info!(%addr, dir = %config.dir.display(), "listening");
    serve(listener, &config, shutdown_signal()).await
}

/// Serves on `listener` until `shutdown` completes; responses in flight then
/// get `config.shutdown_grace` to finish before they are dropped.
pub async fn serve(
    listener: tokio::net::TcpListener,
    config: &Config,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let app = router(&config.dir, config)?;
    let (tx, mut rx) = tokio::sync::watch::channel(false);
    let signal = async move {
        shutdown.await;
        tracing::info!("shutting down");
        let _ = tx.send(true);
    };
    let server = axum::serve(
        conn::StallListener::new(listener, config.stall_timeout),
        app,
    )
    .with_graceful_shutdown(signal);
    let grace = config.shutdown_grace;
    tokio::select! {
        r = server => r?,
        _ = async move {
            let _ = rx.wait_for(|&v| v).await;
            tokio::time::sleep(grace).await;
        } => tracing::warn!("grace period over; dropping the responses still in flight"),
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
