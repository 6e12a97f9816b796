//! Who watches live: each open console page or Foxglove socket is
//! registered while it lasts and journalled (`watched`, from when to when)
//! when it ends, within the caller's audit budget.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use super::Principal;
use super::audit::AuditLog;
use crate::journal::{Entry, EntryKind};
use crate::sync::lock;

/// How someone watches live.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Watch {
    /// The console's page (`/api/ws`).
    Console,
    Foxglove,
}

impl Watch {
    pub fn as_str(self) -> &'static str {
        match self {
            Watch::Console => "console",
            Watch::Foxglove => "Foxglove",
        }
    }
}

/// Live connections: who, how, since when (Unix s), by id.
type Open = Arc<Mutex<HashMap<u64, (Principal, Watch, f64)>>>;

#[derive(Default)]
pub struct Watchers {
    open: Open,
    next: AtomicU64,
}

fn watched(p: Principal, how: Watch, since: f64, until: f64) -> Entry {
    Entry::new(EntryKind::Watched, p.name).detail(serde_json::json!({
        "via": how.as_str(), "role": p.role, "from_unix_s": since, "to_unix_s": until,
    }))
}

impl Watchers {
    /// Registers a live connection of `p` until the guard drops.
    pub fn watch(&self, p: &Principal, how: Watch, audit: &AuditLog) -> Watching {
        let id = self.next.fetch_add(1, Ordering::Relaxed);
        lock(&self.open).insert(id, (p.clone(), how, crate::clock::unix_s_now()));
        Watching {
            id,
            open: self.open.clone(),
            audit: audit.clone(),
        }
    }

    /// Journals every open connection as ended now (shutdown: before the
    /// journal's last flush; their guards then find nothing to write).
    pub fn end_all(&self, audit: &AuditLog) {
        let open: Vec<(Principal, Watch, f64)> = lock(&self.open).drain().map(|(_, w)| w).collect();
        let now = crate::clock::unix_s_now();
        for (p, how, since) in open {
            audit.writer().later(watched(p, how, since, now));
        }
    }

    /// Who watches now: (name, how, since when).
    pub fn list(&self) -> Vec<(String, Watch, f64)> {
        lock(&self.open)
            .values()
            .map(|(p, how, since)| (p.name.clone(), *how, *since))
            .collect()
    }
}

/// A live connection, registered while it lasts; journalled (`watched`,
/// from when to when) when dropped, within the caller's audit budget.
pub struct Watching {
    id: u64,
    open: Open,
    audit: AuditLog,
}

impl Drop for Watching {
    fn drop(&mut self) {
        let Some((p, how, since)) = lock(&self.open).remove(&self.id) else {
            return;
        };
        let who = p.name.clone();
        self.audit.log(&who, watched(p, how, since, crate::clock::unix_s_now()));
    }
}
