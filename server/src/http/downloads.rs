//! Heavy answers (a long trial's CSV and JSON, bundles): built on a
//! blocking thread and streamed in 64 KiB chunks, so no async worker ever
//! builds or holds one. Downloads are bounded per caller and overall, and a
//! client that stops reading is dropped after [`SEND_TIMEOUT`], freeing its
//! thread.

use std::time::Duration;

use tokio::sync::mpsc;

use super::slots::{Slot, Slots};

/// Downloads streaming at once, over every caller.
pub const MAX_DOWNLOADS: usize = 8;
/// Downloads one caller (a token's name) may have streaming at once.
pub const MAX_DOWNLOADS_PER_CALLER: usize = 2;
/// A client that takes no chunk for this long is dropped.
pub const SEND_TIMEOUT: Duration = Duration::from_secs(20);
/// Chunks a download may have in flight: with 64 KiB chunks a slow client
/// holds at most half a megabyte of it in memory.
const CHUNKS_QUEUED: usize = 8;
const CHUNK: usize = 64 * 1024;

/// The downloads streaming now.
pub static DOWNLOADS: Slots = Slots::new(
    "downloads",
    "too_many_downloads",
    MAX_DOWNLOADS_PER_CALLER,
    MAX_DOWNLOADS,
);

/// Streams what `write` writes (on a blocking thread, at bulk priority) as
/// the response body; `slot` is held until the writing ends.
pub fn stream(
    slot: Slot,
    what: &'static str,
    write: impl FnOnce(&mut ChannelWriter) -> std::io::Result<()> + Send + 'static,
) -> axum::body::Body {
    let (tx, rx) = mpsc::channel::<std::io::Result<Vec<u8>>>(CHUNKS_QUEUED);
    let runtime = tokio::runtime::Handle::current();
    tokio::task::spawn_blocking(move || {
        let _slot = slot;
        crate::control::bulk_priority();
        let mut sink = ChannelWriter::new(tx.clone(), runtime.clone(), SEND_TIMEOUT);
        match write(&mut sink).and_then(|()| sink.finish()) {
            Ok(()) => {}
            // The client went away or stopped reading: nothing to tell anyone.
            Err(e) if matches!(e.kind(), std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::TimedOut) => {
                tracing::info!(what, error = %e, "download ended early");
            }
            Err(e) => {
                tracing::error!(what, error = %e, "download failed");
                let _ = runtime.block_on(tx.send_timeout(Err(e), SEND_TIMEOUT));
            }
        }
    });
    axum::body::Body::from_stream(futures_util::stream::unfold(rx, |mut rx| async move {
        rx.recv().await.map(|item| (item, rx))
    }))
}

/// A blocking `Write` that hands 64 KiB chunks to an async response body,
/// waiting at most `timeout` for a slow client; a dropped body is a broken
/// pipe, a client that stopped reading a timeout.
pub struct ChannelWriter {
    tx: mpsc::Sender<std::io::Result<Vec<u8>>>,
    runtime: tokio::runtime::Handle,
    timeout: Duration,
    buf: Vec<u8>,
}

impl ChannelWriter {
    pub fn new(
        tx: mpsc::Sender<std::io::Result<Vec<u8>>>,
        runtime: tokio::runtime::Handle,
        timeout: Duration,
    ) -> ChannelWriter {
        ChannelWriter {
            tx,
            runtime,
            timeout,
            buf: Vec::with_capacity(CHUNK),
        }
    }

    fn send(&mut self) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let chunk = std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK));
        self.runtime
            .block_on(self.tx.send_timeout(Ok(chunk), self.timeout))
            .map_err(|e| match e {
                mpsc::error::SendTimeoutError::Timeout(_) => std::io::Error::from(std::io::ErrorKind::TimedOut),
                mpsc::error::SendTimeoutError::Closed(_) => std::io::Error::from(std::io::ErrorKind::BrokenPipe),
            })
    }

    pub fn finish(&mut self) -> std::io::Result<()> {
        self.send()
    }
}

impl std::io::Write for ChannelWriter {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        let room = CHUNK - self.buf.len();
        let n = room.min(data.len());
        self.buf.extend_from_slice(&data[..n]);
        if self.buf.len() == CHUNK {
            self.send()?;
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::io::Write;
    use std::time::Instant;

    use super::*;
    use crate::access::{Principal, Role};

    #[test]
    fn a_client_that_stops_reading_frees_the_writer() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .unwrap();
        let (tx, _rx) = mpsc::channel(1);
        let handle = rt.handle().clone();
        let started = Instant::now();
        // The runtime must run for the timer: drive it from another thread.
        let writer = std::thread::spawn(move || {
            let mut w = ChannelWriter::new(tx, handle, Duration::from_millis(100));
            let chunk = vec![0u8; CHUNK];
            (0..10).try_for_each(|_| w.write_all(&chunk)).unwrap_err().kind()
        });
        rt.block_on(async {
            while !writer.is_finished() {
                tokio::time::sleep(Duration::from_millis(10)).await;
                assert!(started.elapsed() < Duration::from_secs(10), "the writer never gave up");
            }
        });
        assert_eq!(writer.join().unwrap(), std::io::ErrorKind::TimedOut);
    }

    #[test]
    fn downloads_are_bounded_per_caller() {
        use axum::http::StatusCode;
        let p = Principal {
            name: "downloads-test-caller".into(),
            role: Role::Viewer,
        };
        let held: Vec<_> = (0..MAX_DOWNLOADS_PER_CALLER)
            .map(|_| DOWNLOADS.take(&p).unwrap())
            .collect();
        let refused = DOWNLOADS.take(&p).err().unwrap();
        assert_eq!(refused.status, StatusCode::TOO_MANY_REQUESTS);
        drop(held);
        assert!(DOWNLOADS.take(&p).is_ok(), "a slot is freed when its download ends");
    }
}
