//! The audit log's writing: each caller's authenticated writes (and other
//! entries a caller can cause at will: failed sign-ins, watches),
//! journalled within a per-caller token bucket so no caller can flood the
//! journal. What is not logged (over the rate, or the queue full) is
//! counted.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::Principal;
use crate::journal::{Entry, EntryKind, JournalWriter};
use crate::sync::lock;

/// Audited requests one caller may log per second, on average…
pub const AUDIT_RATE_PER_S: f64 = 20.0;
/// …and in a burst.
pub const AUDIT_BURST: f64 = 200.0;
/// A logged path keeps at most this many characters.
pub const MAX_AUDIT_PATH_CHARS: usize = 256;
/// Budgets kept at most (full ones are forgotten first).
const MAX_BUDGETS: usize = 10_000;

/// The journal's writer behind a budget per caller. Cheap to clone (the
/// clones share budgets and the count).
#[derive(Clone)]
pub struct AuditLog {
    writer: JournalWriter,
    /// Each caller's budget: tokens left, and when it was last filled.
    budgets: Arc<Mutex<HashMap<String, (f64, Instant)>>>,
    /// Entries not logged: over a caller's rate, or the queue full.
    dropped: Arc<AtomicU64>,
}

impl AuditLog {
    pub fn new(writer: JournalWriter) -> AuditLog {
        AuditLog {
            writer,
            budgets: Arc::default(),
            dropped: Arc::default(),
        }
    }

    /// The writer itself, for entries that are not budgeted (sign-ins,
    /// control changes).
    pub fn writer(&self) -> &JournalWriter {
        &self.writer
    }

    /// Queues `entry` if `who`'s budget allows; counts it otherwise.
    pub fn log(&self, who: &str, entry: Entry) {
        if !self.allowed(who) || !self.writer.later_audit(entry) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records an authenticated write through the API (off the caller's
    /// thread). `route` is the route it matched (`None`: no route, and so
    /// no session either); the path is kept to [`MAX_AUDIT_PATH_CHARS`].
    pub fn request(&self, who: &Principal, method: &str, path: &str, route: Option<&str>, status: u16) {
        if !self.allowed(&who.name) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        // `/api/sessions/{id}/…` belongs to that session.
        let session = route.filter(|r| r.starts_with("/api/sessions/{id}")).and_then(|_| {
            path.strip_prefix("/api/sessions/")
                .and_then(|rest| rest.split('/').next())
                .and_then(|id| id.parse::<u64>().ok())
        });
        let kept: String = path.chars().take(MAX_AUDIT_PATH_CHARS).collect();
        let mut entry = Entry::new(EntryKind::Audit, who.name.clone()).detail(serde_json::json!({
            "method": method, "path": kept, "truncated": kept.len() < path.len(),
            "route": route, "status": status, "role": who.role,
        }));
        entry.session = session;
        if !self.writer.later_audit(entry) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Entries not logged since start.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// A token bucket per key: [`AUDIT_BURST`] at once, then
    /// [`AUDIT_RATE_PER_S`].
    pub fn allowed(&self, who: &str) -> bool {
        let now = Instant::now();
        let mut budgets = lock(&self.budgets);
        if budgets.len() >= MAX_BUDGETS && !budgets.contains_key(who) {
            // A bucket refilled to the brim is the same as none.
            let full = Duration::from_secs_f64(AUDIT_BURST / AUDIT_RATE_PER_S);
            budgets.retain(|_, (_, at)| now.duration_since(*at) < full);
            if budgets.len() >= MAX_BUDGETS {
                return false;
            }
        }
        let (tokens, at) = budgets.entry(who.to_string()).or_insert((AUDIT_BURST, now));
        *tokens = (*tokens + now.duration_since(*at).as_secs_f64() * AUDIT_RATE_PER_S).min(AUDIT_BURST);
        *at = now;
        if *tokens >= 1.0 {
            *tokens -= 1.0;
            true
        } else {
            false
        }
    }

    /// Counts an entry the caller chose not to log.
    pub fn count_dropped(&self) {
        self.dropped.fetch_add(1, Ordering::Relaxed);
    }
}
