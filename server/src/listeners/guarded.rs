//! The acceptor both listeners serve through: each connection registered
//! with its listener's [`Connections`], its stream closable from outside,
//! its requests counted and handed a [`Conn`].

use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};

use axum::Router;
use axum::http::{Request, Response, StatusCode};
use axum_server::accept::Accept;
use axum_server::tls_rustls::{RustlsAcceptor, RustlsConfig};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

use super::ConnectionLimits;
use super::registry::{Conn, ConnState, Connections};

/// A connection's stream: fails once its connection is closed from
/// outside (shed or timed out), and frees its place when dropped.
pub struct Tracked<I> {
    inner: I,
    state: Arc<ConnState>,
    conns: Arc<Connections>,
}

impl<I> Drop for Tracked<I> {
    fn drop(&mut self) {
        self.conns.remove(&self.state);
    }
}

fn closed() -> io::Error {
    io::Error::new(io::ErrorKind::ConnectionAborted, "closed by the listener")
}

impl<I> Tracked<I> {
    /// `Pending` from the inner stream: park the waker, then look again so
    /// a close between the two is not missed.
    fn pending<T>(&self, side: usize, cx: &Context<'_>) -> Poll<io::Result<T>> {
        self.state.park(side, cx.waker());
        if self.state.is_closed() {
            Poll::Ready(Err(closed()))
        } else {
            Poll::Pending
        }
    }
}

impl<I: AsyncRead + Unpin> AsyncRead for Tracked<I> {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        if self.state.is_closed() {
            return Poll::Ready(Err(closed()));
        }
        let before = buf.filled().len();
        match Pin::new(&mut self.inner).poll_read(cx, buf) {
            Poll::Pending => self.pending(0, cx),
            Poll::Ready(Ok(())) => {
                if buf.filled().len() > before {
                    self.state.spoke();
                }
                Poll::Ready(Ok(()))
            }
            ready => ready,
        }
    }
}

impl<I: AsyncWrite + Unpin> AsyncWrite for Tracked<I> {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        if self.state.is_closed() {
            return Poll::Ready(Err(closed()));
        }
        match Pin::new(&mut self.inner).poll_write(cx, buf) {
            Poll::Pending => self.pending(1, cx),
            ready => ready,
        }
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        if self.state.is_closed() {
            return Poll::Ready(Err(closed()));
        }
        match Pin::new(&mut self.inner).poll_flush(cx) {
            Poll::Pending => self.pending(1, cx),
            ready => ready,
        }
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        if self.state.is_closed() {
            return Poll::Ready(Err(closed()));
        }
        match Pin::new(&mut self.inner).poll_write_vectored(cx, bufs) {
            Poll::Pending => self.pending(1, cx),
            ready => ready,
        }
    }
    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// The service of one connection: counts its requests (a connection with
/// one in flight is never timed out), hands each a [`Conn`], and marks a
/// connection that became a WebSocket.
#[derive(Clone)]
pub struct ConnService<S> {
    inner: S,
    state: Arc<ConnState>,
    conns: Arc<Connections>,
}

/// Ends the request's count however its future ends (dropped included).
struct InFlight {
    state: Arc<ConnState>,
    conns: Arc<Connections>,
}

impl Drop for InFlight {
    fn drop(&mut self) {
        self.state.request_ended(self.conns.now_ms());
    }
}

type BoxFuture<T> = Pin<Box<dyn Future<Output = T> + Send>>;

impl<S, B, R> tower_service::Service<Request<B>> for ConnService<S>
where
    S: tower_service::Service<Request<B>, Response = Response<R>>,
    S::Future: Send + 'static,
    S::Error: 'static,
    R: 'static,
{
    type Response = Response<R>;
    type Error = S::Error;
    type Future = BoxFuture<Result<Response<R>, S::Error>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, mut req: Request<B>) -> Self::Future {
        self.state.request_started();
        let guard = InFlight {
            state: self.state.clone(),
            conns: self.conns.clone(),
        };
        req.extensions_mut().insert(Conn(self.state.clone()));
        let fut = self.inner.call(req);
        Box::pin(async move {
            let resp = fut.await;
            if let Ok(r) = &resp
                && r.status() == StatusCode::SWITCHING_PROTOCOLS
            {
                guard.state.upgraded();
            }
            drop(guard);
            resp
        })
    }
}

/// Registers each accepted connection with `conns` (shedding or refusing
/// at the cap) before anything else, TLS included, reads from it.
#[derive(Clone)]
pub struct Guarded {
    conns: Arc<Connections>,
    waiting: Arc<std::sync::atomic::AtomicUsize>,
}

impl Guarded {
    pub fn new(conns: Arc<Connections>) -> Guarded {
        Guarded {
            conns,
            waiting: Arc::default(),
        }
    }
}

/// A new connection may take this long to send its first bytes before it
/// is counted: one that speaks (a stop's request) is then admitted as
/// having spoken, and shedding takes silent sockets first.
const FIRST_BYTES_WAIT: std::time::Duration = std::time::Duration::from_millis(50);
/// Connections waiting for their first bytes at once, at most (their
/// descriptors come out of the reserve); beyond it, a connection is
/// admitted without waiting.
const MAX_WAITING: usize = 64;

/// A stream that can say when it has bytes to read.
pub trait Readable {
    fn readable(&self) -> impl Future<Output = io::Result<()>> + Send;
}

impl Readable for tokio::net::TcpStream {
    fn readable(&self) -> impl Future<Output = io::Result<()>> + Send {
        tokio::net::TcpStream::readable(self)
    }
}

#[cfg(unix)]
impl Readable for tokio::net::UnixStream {
    fn readable(&self) -> impl Future<Output = io::Result<()>> + Send {
        tokio::net::UnixStream::readable(self)
    }
}

impl<I, S> Accept<I, S> for Guarded
where
    I: Readable + Send + 'static,
    S: Send + 'static,
{
    type Stream = Tracked<I>;
    type Service = ConnService<S>;
    type Future = BoxFuture<io::Result<(Tracked<I>, ConnService<S>)>>;

    fn accept(&self, stream: I, service: S) -> Self::Future {
        let conns = self.conns.clone();
        let waiting = self.waiting.clone();
        Box::pin(async move {
            use std::sync::atomic::Ordering;
            let spoke = if waiting.fetch_add(1, Ordering::AcqRel) < MAX_WAITING {
                let r = tokio::time::timeout(FIRST_BYTES_WAIT, stream.readable()).await;
                waiting.fetch_sub(1, Ordering::AcqRel);
                matches!(r, Ok(Ok(())))
            } else {
                waiting.fetch_sub(1, Ordering::AcqRel);
                false
            };
            let Some(state) = conns.admit() else {
                return Err(io::Error::other("at the connection cap"));
            };
            if spoke {
                state.spoke();
            }
            Ok((
                Tracked {
                    inner: stream,
                    state: state.clone(),
                    conns: conns.clone(),
                },
                ConnService {
                    inner: service,
                    state,
                    conns,
                },
            ))
        })
    }
}

/// Connections the kernel queues before the accept loop takes them: a
/// burst of a flood must not push a stop's connection out of the queue
/// (the kernel caps it at `net.core.somaxconn`).
const BACKLOG: libc::c_int = 4096;

/// `listen` again with [`BACKLOG`] (std's own is 128).
fn deepen_backlog(listener: &std::net::TcpListener) {
    #[cfg(unix)]
    {
        use std::os::fd::AsRawFd;
        // SAFETY: listen on a socket this listener owns, already listening.
        let _ = unsafe { libc::listen(listener.as_raw_fd(), BACKLOG) };
    }
    #[cfg(not(unix))]
    let _ = listener;
}

/// Serves `router` on `listener` (over TLS with `tls`) through [`Guarded`]
/// with `limits`' timeouts, until `handle` shuts it down. The registry's
/// reaper runs on the calling runtime beside it (one per registry, however
/// many listeners share it).
pub async fn serve(
    listener: std::net::TcpListener,
    tls: Option<RustlsConfig>,
    conns: Arc<Connections>,
    limits: ConnectionLimits,
    handle: axum_server::Handle<SocketAddr>,
    router: Router,
) -> io::Result<()> {
    conns.start_reaper(limits);
    deepen_backlog(&listener);
    let service = router.into_make_service_with_connect_info::<SocketAddr>();
    let mut server = axum_server::from_tcp(listener)?
        .handle(handle)
        // Refused and shed connections are counted by the registry; a
        // failed handshake needs no log line per connection.
        .accept_error_handler(|_, _| {});
    // Bounds a later request head on a keep-alive connection (the first
    // one is the reaper's); hyper starts this clock when it waits for a head.
    server
        .http_builder()
        .http1()
        .header_read_timeout(limits.keep_alive_idle());
    let guarded = Guarded::new(conns);
    match tls {
        Some(tls) => {
            let acceptor = RustlsAcceptor::new(tls)
                .handshake_timeout(limits.tls_handshake_timeout())
                .acceptor(guarded);
            server.acceptor(acceptor).serve(service).await
        }
        None => server.acceptor(guarded).serve(service).await,
    }
}

/// Serves `router` on a Unix-domain socket through [`Guarded`], as
/// [`serve`] does a TCP one (no TLS: the file's permissions guard it).
#[cfg(unix)]
pub async fn serve_unix(
    listener: std::os::unix::net::UnixListener,
    conns: Arc<Connections>,
    limits: ConnectionLimits,
    handle: axum_server::Handle<std::os::unix::net::SocketAddr>,
    router: Router,
) -> io::Result<()> {
    conns.start_reaper(limits);
    let mut server = axum_server::from_unix(listener)?
        .handle(handle)
        .accept_error_handler(|_, _| {});
    server
        .http_builder()
        .http1()
        .header_read_timeout(limits.keep_alive_idle());
    server
        .acceptor(Guarded::new(conns))
        .serve(router.into_make_service())
        .await
}
