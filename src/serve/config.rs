//! lfm-serve's settings and the constants its routes share.

use std::path::PathBuf;
use std::time::Duration;

/// Media type of archives.
pub const ARCHIVE_TYPE: &str = "application/vnd.lfm";
/// Slowest throttle accepted (bytes/s): slower pieces would trip the stall timer.
pub const MIN_RATE: u64 = 1024;

/// Server settings.
#[derive(Debug, Clone)]
pub struct Config {
    /// The folder of archives.
    pub dir: PathBuf,
    /// Listen address (`host:port`; port 0 picks one).
    pub addr: String,
    /// Longest time to produce a response's headers.
    pub request_timeout: Duration,
    /// Longest a connection may wait on a read or write without progress.
    pub stall_timeout: Duration,
    /// How long in-flight responses may go on after SIGTERM or Ctrl-C.
    pub shutdown_grace: Duration,
    /// Recently read archive bytes kept in memory (0: none).
    pub cache_bytes: u64,
    /// Event-loop threads [`super::run`] starts (0: one per core).
    pub workers: usize,
}

impl Default for Config {
    fn default() -> Self {
        // 30 s to answer covers a cold disk; a minute without progress is a
        // dead client (nginx's send_timeout is 60 s); throttled streams can
        // outlast any grace, so shutdown waits 5 s and then drops them.
        Config {
            dir: PathBuf::from("."),
            addr: "127.0.0.1:8080".into(),
            request_timeout: Duration::from_secs(30),
            stall_timeout: Duration::from_secs(60),
            shutdown_grace: Duration::from_secs(5),
            // 32 MiB holds the heads and first terms of a folder of demo-sized
            // archives and keeps 1,000 throttled streams under 100 MB resident.
            cache_bytes: 32 << 20,
            workers: 0,
        }
    }
}
