//! The journal's writer thread: entries whose callers must not wait for an
//! fsync (the e-stop, control changes, the audit log) are queued here and
//! written in order on a thread of their own. The queue is bounded, and the
//! audit log may fill only part of it, so a flood of audited requests never
//! crowds out an e-stop's entry; what is refused is counted.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Sender, channel};

use super::{Entry, Journal};

/// Entries waiting at most.
pub const MAX_QUEUED: usize = 10_000;
/// Audit entries are queued only while fewer than this many wait.
pub const MAX_QUEUED_FOR_AUDIT: usize = 2_000;

#[derive(Default)]
struct Counts {
    queued: AtomicUsize,
    dropped: AtomicU64,
}

/// A handle on the writer thread; clones share it. The thread ends when the
/// last handle is dropped, after writing what is queued.
#[derive(Clone)]
pub struct JournalWriter {
    tx: Sender<Entry>,
    counts: Arc<Counts>,
}

impl JournalWriter {
    pub fn start(journal: Arc<Journal>) -> std::io::Result<JournalWriter> {
        let (tx, rx) = channel::<Entry>();
        let counts = Arc::new(Counts::default());
        let written = counts.clone();
        std::thread::Builder::new().name("journal".into()).spawn(move || {
            for entry in rx {
                if let Err(e) = journal.append(&entry) {
                    tracing::error!(error = %e, kind = ?entry.kind, "journal entry lost");
                }
                written.queued.fetch_sub(1, Ordering::SeqCst);
            }
        })?;
        Ok(JournalWriter { tx, counts })
    }

    /// Queues `entry`; never blocks. Refused (counted, logged) only when
    /// [`MAX_QUEUED`] entries wait.
    pub fn later(&self, entry: Entry) {
        if !self.queue(entry, MAX_QUEUED) {
            self.counts.dropped.fetch_add(1, Ordering::Relaxed);
            tracing::error!("the journal's queue is full; entry lost");
        }
    }

    /// Queues an audit entry while fewer than [`MAX_QUEUED_FOR_AUDIT`] wait;
    /// false when refused (the caller counts it).
    pub fn later_audit(&self, entry: Entry) -> bool {
        self.queue(entry, MAX_QUEUED_FOR_AUDIT)
    }

    fn queue(&self, entry: Entry, limit: usize) -> bool {
        if self.counts.queued.fetch_add(1, Ordering::SeqCst) >= limit {
            self.counts.queued.fetch_sub(1, Ordering::SeqCst);
            return false;
        }
        if let Err(e) = self.tx.send(entry) {
            self.counts.queued.fetch_sub(1, Ordering::SeqCst);
            tracing::error!(kind = ?e.0.kind, "the journal writer has stopped; entry lost");
            return false;
        }
        true
    }

    /// Waits until every queued entry is written; false at `deadline`.
    pub fn flush(&self, deadline: std::time::Duration) -> bool {
        let end = std::time::Instant::now() + deadline;
        while self.counts.queued.load(Ordering::SeqCst) > 0 {
            if std::time::Instant::now() >= end {
                return false;
            }
            // The writer fsyncs per entry: a millisecond is its own pace.
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        true
    }

    /// Entries other than audit ones refused since start.
    pub fn dropped(&self) -> u64 {
        self.counts.dropped.load(Ordering::Relaxed)
    }
}
