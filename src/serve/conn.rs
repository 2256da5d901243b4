//! Connections that close when they stall. hyper has no write timeout, so a
//! client that stops reading would hold its socket, its file and its task
//! forever; and an idle or trickling request (slowloris) would hold a
//! connection likewise. Each connection here fails once a read or a write
//! has waited longer than the stall limit without progress.

use std::io;
use std::pin::Pin;
use std::task::{Context, Poll, ready};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::time::{Instant, Sleep};

/// A TCP listener whose connections time out when stalled.
pub struct StallListener {
    inner: TcpListener,
    limit: Duration,
}

impl StallListener {
    /// Wraps `inner`; `limit` is the longest wait a read or write may have.
    pub fn new(inner: TcpListener, limit: Duration) -> StallListener {
        StallListener { inner, limit }
    }

    /// The next connection; failures to accept are logged and waited out.
    pub async fn accept(&mut self) -> (StallStream, std::net::SocketAddr) {
        loop {
            match self.inner.accept().await {
                Ok((s, a)) => {
                    let _ = s.set_nodelay(true);
                    return (StallStream::new(s, self.limit), a);
                }
                // Out of file descriptors and the like: wait, do not spin.
                Err(e) => {
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            }
        }
    }
}

/// A TCP stream with read and write stall timers.
pub struct StallStream {
    inner: TcpStream,
    limit: Duration,
    read_timer: Pin<Box<Sleep>>,
    read_waiting: bool,
    write_timer: Pin<Box<Sleep>>,
    write_waiting: bool,
}

impl StallStream {
    fn new(inner: TcpStream, limit: Duration) -> StallStream {
        StallStream {
            inner,
            limit,
            read_timer: Box::pin(tokio::time::sleep(limit)),
            read_waiting: false,
            write_timer: Box::pin(tokio::time::sleep(limit)),
            write_waiting: false,
        }
    }
}

impl StallStream {
    /// A write went through. hyper keeps a read pending while it sends a
    /// response (to notice a closed connection), so progress either way
    /// counts: a long, healthy stream is not a stalled read.
    fn wrote(&mut self) {
        self.write_waiting = false;
        if self.read_waiting {
            self.read_timer.as_mut().reset(Instant::now() + self.limit);
        }
    }
}

/// Arms `timer` when a wait starts; fails when it fires.
fn stalled(
    timer: &mut Pin<Box<Sleep>>,
    waiting: &mut bool,
    limit: Duration,
    cx: &mut Context<'_>,
) -> Poll<io::Error> {
    if !*waiting {
        *waiting = true;
        timer.as_mut().reset(Instant::now() + limit);
    }
    ready!(timer.as_mut().poll(cx));
    Poll::Ready(io::Error::new(
        io::ErrorKind::TimedOut,
        "connection stalled",
    ))
}

impl AsyncRead for StallStream {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        match Pin::new(&mut this.inner).poll_read(cx, buf) {
            Poll::Ready(r) => {
                this.read_waiting = false;
                Poll::Ready(r)
            }
            Poll::Pending => {
                stalled(&mut this.read_timer, &mut this.read_waiting, this.limit, cx).map(Err)
            }
        }
    }
}

impl StallStream {
    /// The outcome of a write attempt: progress clears the stall, a wait
    /// arms (or fires) the write timer.
    fn after_write(
        &mut self,
        r: Poll<io::Result<usize>>,
        cx: &mut Context<'_>,
    ) -> Poll<io::Result<usize>> {
        match r {
            Poll::Ready(r) => {
                self.wrote();
                Poll::Ready(r)
            }
            Poll::Pending => stalled(
                &mut self.write_timer,
                &mut self.write_waiting,
                self.limit,
                cx,
            )
            .map(Err),
        }
    }
}

impl AsyncWrite for StallStream {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let r = Pin::new(&mut this.inner).poll_write(cx, buf);
        this.after_write(r, cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        #[cfg(target_os = "linux")]
        if let Some(r) = zero_copy::poll_send(&this.inner, cx, bufs) {
            return this.after_write(r, cx);
        }
        let r = Pin::new(&mut this.inner).poll_write_vectored(cx, bufs);
        this.after_write(r, cx)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_shutdown(cx)
    }
}

/// A file block, and the response head before it if there is one, in one
/// attempt: the head with `MSG_MORE` (so head and body leave in full
/// segments, as nginx's `tcp_nopush` does), the block with `sendfile` from
/// its file ([`super::sendfile`]), as nginx's `sendfile on` sends every
/// block. For a small range the copy into the socket was the largest single
/// cost; for whole files, copying each block took 1.7 ms of kernel time per
/// 5 MB archive against 0.7 ms sent from the file, and with 100 clients on
/// two cores that time is what the clients lack. (One client over loopback
/// runs faster with copies, 1.3x nginx against 1.0-1.1x, because its
/// reads then find the bytes in cache; over a network the receiver's copy
/// is on another machine.)
#[cfg(target_os = "linux")]
mod zero_copy {
    use super::super::sendfile;
    use rustix::net::{SendAncillaryBuffer, SendFlags};
    use std::io;
    use std::os::fd::AsFd;
    use std::task::{Context, Poll};
    use tokio::io::Interest;
    use tokio::net::TcpStream;

    /// `None` unless `bufs` holds a file block, after nothing or after a
    /// head (the caller then writes as usual); otherwise the outcome,
    /// counted like a `writev`: a prefix of `bufs`.
    pub(super) fn poll_send(
        s: &TcpStream,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Option<Poll<io::Result<usize>>> {
        let run = sendfile::run(bufs)?;
        Some(loop {
            match s.poll_write_ready(cx) {
                Poll::Pending => break Poll::Pending,
                Poll::Ready(Err(e)) => break Poll::Ready(Err(e)),
                Poll::Ready(Ok(())) => {}
            }
            match s.try_io(Interest::WRITABLE, || {
                send(s, &bufs[..run.first], &bufs[run.first], &run)
            }) {
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => continue,
                r => break Poll::Ready(r),
            }
        })
    }

    /// One attempt: `head`, then the run's bytes from its file (`first` is
    /// the run's first slice, its bytes in memory). Returns the bytes sent;
    /// `WouldBlock` only when nothing was.
    fn send(
        sock: &TcpStream,
        head: &[io::IoSlice<'_>],
        first: &[u8],
        run: &sendfile::Run,
    ) -> io::Result<usize> {
        let head_len: usize = head.iter().map(|b| b.len()).sum();
        let sent = if head.is_empty() {
            0
        } else {
            rustix::net::sendmsg(
                sock.as_fd(),
                head,
                &mut SendAncillaryBuffer::default(),
                SendFlags::MORE | SendFlags::NOSIGNAL,
            )?
        };
        if sent < head_len {
            return Ok(sent);
        }
        let mut off = run.offset;
        match rustix::fs::sendfile(sock.as_fd(), run.file.as_fd(), Some(&mut off), run.len) {
            Ok(n) if n > 0 => Ok(sent + n),
            // The head went; the body waits for the next call.
            _ if sent > 0 => Ok(sent),
            Err(e) if io::Error::from(e).kind() == io::ErrorKind::WouldBlock => Err(e.into()),
            // The file ended early (truncated in place) or refuses
            // sendfile: the first block in memory holds the same bytes.
            _ => Ok(rustix::net::send(sock.as_fd(), first, SendFlags::NOSIGNAL)?),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    /// Both directions: a peer that never reads makes writes fail once the
    /// socket buffers are full; one that never writes makes reads fail.
    #[tokio::test]
    async fn stalled_reads_and_writes_fail_after_the_limit() {
        let l = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = l.local_addr().expect("addr");
        let mut listener = StallListener::new(l, Duration::from_millis(300));
        let peer = tokio::spawn(async move {
            let s = TcpStream::connect(addr).await.expect("connect");
            // Hold the connection without reading or writing.
            tokio::time::sleep(Duration::from_secs(10)).await;
            drop(s);
        });
        let (mut s, _) = listener.accept().await;
        let started = Instant::now();
        let mut buf = [0u8; 16];
        let e = s.read(&mut buf).await.expect_err("read should stall");
        assert_eq!(e.kind(), io::ErrorKind::TimedOut);
        assert!(started.elapsed() >= Duration::from_millis(250));
        let piece = vec![0u8; 1 << 16];
        let mut sent = 0usize;
        let e = loop {
            match s.write(&piece).await {
                Ok(n) => sent += n,
                Err(e) => break e,
            }
            assert!(sent < 1 << 30, "wrote 1 GiB to a peer that never reads");
        };
        assert_eq!(e.kind(), io::ErrorKind::TimedOut);
        assert!(sent > 0);
        peer.abort();
    }

    /// A response head and a cached block written as hyper writes them (one
    /// vectored write, then what is left): the peer gets exactly the head
    /// and the block's bytes, sent from the file while it is intact and from
    /// memory once it has been truncated in place under the block.
    #[cfg(target_os = "linux")]
    #[tokio::test]
    async fn a_head_and_a_cached_block_arrive_whole_even_if_the_file_shrank() {
        use std::io::Write;
        use std::sync::Arc;
        let data: Vec<u8> = (0..100_000u32).map(|i| (i % 251) as u8).collect();
        let mut f = tempfile::tempfile().expect("temp file");
        f.write_all(&data).expect("write");
        let file = Arc::new(f);
        let block = super::super::sendfile::block(data.clone(), &file, 0);
        let head = b"HTTP/1.1 206 Partial Content\r\ncontent-length: 70000\r\n\r\n".to_vec();
        for shrink in [false, true] {
            if shrink {
                file.set_len(1000).expect("truncate");
            }
            let l = TcpListener::bind("127.0.0.1:0").await.expect("bind");
            let addr = l.local_addr().expect("addr");
            let reader = tokio::spawn(async move {
                let mut s = TcpStream::connect(addr).await.expect("connect");
                let mut got = Vec::new();
                s.read_to_end(&mut got).await.expect("read");
                got
            });
            let mut listener = StallListener::new(l, Duration::from_secs(10));
            let (mut s, _) = listener.accept().await;
            let body = block.slice(20_000..90_000);
            let mut bufs = [io::IoSlice::new(&head), io::IoSlice::new(&body)];
            let mut left = &mut bufs[..];
            while !left.is_empty() {
                let n = s.write_vectored(left).await.expect("write");
                assert!(n > 0);
                io::IoSlice::advance_slices(&mut left, n);
            }
            s.shutdown().await.expect("shutdown");
            let got = reader.await.expect("reader");
            let mut want = head.clone();
            want.extend_from_slice(&data[20_000..90_000]);
            assert_eq!(got.len(), want.len(), "shrunk: {shrink}");
            assert!(got == want, "shrunk: {shrink}: bytes differ");
        }
    }
}
