//! The journal's writer thread: entries whose callers must not wait for an
//! fsync are queued here and written on a thread of their own. Two lanes:
//! the urgent one (the e-stop and its reset, control changes) is always
//! written first, so a queue full of audit rows never delays them by more
//! than the entry being written; the normal one is bounded, and the audit
//! log may fill only part of it. What is refused is counted.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use super::{Entry, Journal};
use crate::sync::lock as guard;

/// Entries waiting at most (both lanes).
pub const MAX_QUEUED: usize = 10_000;
/// Audit entries are queued only while fewer than this many wait.
pub const MAX_QUEUED_FOR_AUDIT: usize = 2_000;

/// How long a caller waits for a durable entry (control changes, the
/// e-stop's reset) before answering anyway, with the loss logged.
pub const DURABLE_DEADLINE: Duration = Duration::from_secs(5);

/// How often the writer deletes audit rows past their retention.
pub const PRUNE_INTERVAL: Duration = Duration::from_secs(3600);

/// Set once an entry is on disk (or lost: then `Some(false)`).
type Done = Arc<(Mutex<Option<bool>>, Condvar)>;

#[derive(Default)]
struct Lanes {
    urgent: VecDeque<(Entry, Option<Done>)>,
    normal: VecDeque<Entry>,
    /// Popped but not yet written.
    writing: usize,
    closed: bool,
}

impl Lanes {
    fn waiting(&self) -> usize {
        self.urgent.len() + self.normal.len() + self.writing
    }
}

struct Shared {
    lanes: Mutex<Lanes>,
    wake: Condvar,
    dropped: AtomicU64,
}

/// A handle on the writer thread; clones share it. The thread ends when the
/// last handle is dropped, after writing what is queued.
#[derive(Clone)]
pub struct JournalWriter {
    shared: Arc<Shared>,
    _owner: Arc<Owner>,
}

/// Closes the lanes when the last handle goes.
struct Owner(Arc<Shared>);

impl Drop for Owner {
    fn drop(&mut self) {
        guard(&self.0.lanes).closed = true;
        self.0.wake.notify_all();
    }
}

impl JournalWriter {
    /// `audit_retention`: audit rows older than this are deleted at start
    /// and every [`PRUNE_INTERVAL`] (`None` keeps them).
    pub fn start(journal: Arc<Journal>, audit_retention: Option<Duration>) -> std::io::Result<JournalWriter> {
        let shared = Arc::new(Shared {
            lanes: Mutex::new(Lanes::default()),
            wake: Condvar::new(),
            dropped: AtomicU64::new(0),
        });
        let s = shared.clone();
        std::thread::Builder::new()
            .name("journal".into())
            .spawn(move || write_loop(&journal, &s, audit_retention))?;
        Ok(JournalWriter {
            _owner: Arc::new(Owner(shared.clone())),
            shared,
        })
    }

    /// Queues `entry` in the normal lane; never blocks. Refused (counted,
    /// logged) only when [`MAX_QUEUED`] entries wait.
    pub fn later(&self, entry: Entry) {
        if !self.push_normal(entry, MAX_QUEUED) {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            tracing::error!("the journal's queue is full; entry lost");
        }
    }

    /// Queues an audit entry while fewer than [`MAX_QUEUED_FOR_AUDIT`] wait;
    /// false when refused (the caller counts it).
    pub fn later_audit(&self, entry: Entry) -> bool {
        self.push_normal(entry, MAX_QUEUED_FOR_AUDIT)
    }

    /// Queues `entry` ahead of everything in the normal lane; never blocks
    /// beyond the queue's short lock (the e-stop's path).
    pub fn urgent(&self, entry: Entry) {
        self.push_urgent(entry, None);
    }

    /// Queues `entry` ahead of the normal lane and waits until it is on
    /// disk; false if it was lost or `deadline` passed. Blocks: call it off
    /// the async workers.
    pub fn durable(&self, entry: Entry, deadline: Duration) -> bool {
        let done: Done = Arc::default();
        self.push_urgent(entry, Some(done.clone()));
        let (lock, cv) = &*done;
        let end = Instant::now() + deadline;
        let mut state = guard(lock);
        while state.is_none() {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                tracing::error!("a journal entry was not on disk before its deadline");
                return false;
            }
            state = cv.wait_timeout(state, left).unwrap_or_else(|e| e.into_inner()).0;
        }
        state.unwrap_or(false)
    }

    fn push_urgent(&self, entry: Entry, done: Option<Done>) {
        let mut lanes = guard(&self.shared.lanes);
        if lanes.waiting() >= MAX_QUEUED + MAX_QUEUED_FOR_AUDIT {
            drop(lanes);
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
            tracing::error!(kind = ?entry.kind, "the journal's queue is full; urgent entry lost");
            if let Some(d) = done {
                finish(&d, false);
            }
            return;
        }
        lanes.urgent.push_back((entry, done));
        drop(lanes);
        self.shared.wake.notify_one();
    }

    fn push_normal(&self, entry: Entry, limit: usize) -> bool {
        let mut lanes = guard(&self.shared.lanes);
        if lanes.waiting() >= limit {
            return false;
        }
        lanes.normal.push_back(entry);
        drop(lanes);
        self.shared.wake.notify_one();
        true
    }

    /// Waits until every queued entry is written; false at `deadline`.
    pub fn flush(&self, deadline: Duration) -> bool {
        let end = Instant::now() + deadline;
        while guard(&self.shared.lanes).waiting() > 0 {
            if Instant::now() >= end {
                return false;
            }
            // The writer fsyncs per entry: a millisecond is its own pace.
            std::thread::sleep(Duration::from_millis(1));
        }
        true
    }

    /// Entries other than audit ones refused since start.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

fn finish(done: &Done, written: bool) {
    *guard(&done.0) = Some(written);
    done.1.notify_all();
}

/// Audit rows deleted per statement: the urgent lane waits at most one batch.
pub const PRUNE_BATCH: usize = 1000;

/// Deletes one batch of audit rows past `retention`; true when more may be left.
fn prune(journal: &Journal, retention: Duration) -> bool {
    let before = crate::clock::unix_s_now() - retention.as_secs_f64();
    match journal.prune_audit(before, PRUNE_BATCH) {
        Ok(n) => {
            if n > 0 {
                tracing::info!(rows = n, "audit rows past their retention deleted");
            }
            n == PRUNE_BATCH
        }
        Err(e) => {
            tracing::error!(error = %e, "audit rows past their retention could not be deleted");
            false
        }
    }
}

/// Entries written between two prune batches while a backlog is pruned, so
/// the queue keeps draining.
const ENTRIES_PER_BATCH: usize = 64;

fn write_loop(journal: &Journal, shared: &Shared, retention: Option<Duration>) {
    let mut pruned: Option<Instant> = None;
    let mut written_since_batch = ENTRIES_PER_BATCH;
    loop {
        let due = retention.is_some() && pruned.is_none_or(|t| t.elapsed() >= PRUNE_INTERVAL);
        let mut more = false;
        if let Some(r) = retention
            && due
        {
            if written_since_batch >= ENTRIES_PER_BATCH || guard(&shared.lanes).waiting() == 0 {
                more = prune(journal, r);
                written_since_batch = 0;
                if !more {
                    pruned = Some(Instant::now());
                }
            } else {
                more = true;
            }
        }
        let next = {
            let mut lanes = guard(&shared.lanes);
            loop {
                let next = match lanes.urgent.pop_front() {
                    Some(urgent) => Some(urgent),
                    None => lanes.normal.pop_front().map(|e| (e, None)),
                };
                if let Some(next) = next {
                    lanes.writing += 1;
                    break Some(next);
                }
                if lanes.closed {
                    return;
                }
                if more {
                    break None;
                }
                // Wakes for the hourly prune too, when it is due.
                let until_prune = pruned.map_or(PRUNE_INTERVAL, |t| PRUNE_INTERVAL.saturating_sub(t.elapsed()));
                let (woken, timeout) = shared
                    .wake
                    .wait_timeout(lanes, until_prune.max(Duration::from_millis(1)))
                    .unwrap_or_else(|e| e.into_inner());
                lanes = woken;
                if timeout.timed_out() {
                    break None;
                }
            }
        };
        let Some((entry, done)) = next else {
            continue;
        };
        let written = match journal.append(&entry) {
            Ok(_) => true,
            Err(e) => {
                tracing::error!(error = %e, kind = ?entry.kind, "journal entry lost");
                false
            }
        };
        if let Some(d) = &done {
            finish(d, written);
        }
        guard(&shared.lanes).writing -= 1;
        written_since_batch += 1;
    }
}
