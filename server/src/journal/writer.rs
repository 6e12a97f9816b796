//! The journal's writer thread: entries whose callers must not wait for an
//! fsync (the e-stop, control changes, the audit log) are queued here and
//! written in order on a thread of their own.

use std::sync::Arc;
use std::sync::mpsc::{Sender, channel};

use super::{Entry, Journal};

/// A handle on the writer thread; clones share it. The thread ends when the
/// last handle is dropped, after writing what is queued.
#[derive(Clone)]
pub struct JournalWriter {
    tx: Sender<Entry>,
}

impl JournalWriter {
    pub fn start(journal: Arc<Journal>) -> std::io::Result<JournalWriter> {
        let (tx, rx) = channel::<Entry>();
        std::thread::Builder::new().name("journal".into()).spawn(move || {
            for entry in rx {
                if let Err(e) = journal.append(&entry) {
                    tracing::error!(error = %e, kind = ?entry.kind, "journal entry lost");
                }
            }
        })?;
        Ok(JournalWriter { tx })
    }

    /// Queues `entry`; never blocks.
    pub fn later(&self, entry: Entry) {
        if let Err(e) = self.tx.send(entry) {
            tracing::error!(kind = ?e.0.kind, "the journal writer has stopped; entry lost");
        }
    }
}
