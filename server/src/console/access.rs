//! The `Access` component: who may do what. It owns the tokens, the
//! single-use WebSocket tickets, the control lease and the audit log's
//! writing. Locks: the lease's and the tickets' own mutexes, each held for
//! a lookup; the journal is written by its writer thread, never here.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use crate::access::{ControlLease, Principal, Takeover, Tickets, TokenStore, host_name, origin_host};
use crate::error::ConsoleError;
use crate::events::{Event, EventBus};
use crate::journal::{Entry, EntryKind, JournalWriter};

type Result<T> = std::result::Result<T, ConsoleError>;

/// Audited requests one caller may log per second, on average…
pub const AUDIT_RATE_PER_S: f64 = 20.0;
/// …and in a burst.
pub const AUDIT_BURST: f64 = 200.0;
/// A logged path keeps at most this many characters.
pub const MAX_AUDIT_PATH_CHARS: usize = 256;

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

pub struct Access {
    tokens: TokenStore,
    tickets: Tickets,
    lease: ControlLease,
    /// Pages that may open the WebSocket; empty: the console's own host.
    allowed_origins: Vec<String>,
    writer: JournalWriter,
    events: EventBus,
    /// Each caller's audit budget: tokens left, and when it was last filled.
    audit_budget: Mutex<HashMap<String, (f64, Instant)>>,
    /// Audit entries not logged: over a caller's rate, or the queue full.
    audit_dropped: AtomicU64,
}

impl Access {
    pub fn new(
        tokens: TokenStore,
        lease: ControlLease,
        allowed_origins: Vec<String>,
        writer: JournalWriter,
        events: EventBus,
    ) -> Access {
        Access {
            tokens,
            tickets: Tickets::default(),
            lease,
            allowed_origins: allowed_origins
                .into_iter()
                .map(|o| o.trim_end_matches('/').to_ascii_lowercase())
                .collect(),
            writer,
            events,
            audit_budget: Mutex::new(HashMap::new()),
            audit_dropped: AtomicU64::new(0),
        }
    }

    pub fn authenticate(&self, token: &str) -> Option<Principal> {
        self.tokens.authenticate(token)
    }

    /// `p` holds control (operators only).
    pub fn require(&self, p: &Principal) -> Result<()> {
        Ok(self.lease.require(p)?)
    }

    /// `p` is an operator, holding control or not (notes command nothing).
    pub fn require_operator(&self, p: &Principal) -> Result<()> {
        Ok(ControlLease::require_operator(p)?)
    }

    /// Takes control: free, from a holder idle beyond the limit, or with
    /// `force` (a reason) from anyone. Takeovers are journalled and broadcast.
    pub fn take_control(&self, p: &Principal, force: Option<&str>) -> Result<Takeover> {
        let held_already = self.lease.holder().as_deref() == Some(p.name.as_str());
        let how = self.lease.take(p, force)?;
        let (previous, reason) = match &how {
            Takeover::Free => (None, None),
            Takeover::FromIdle { previous } => (Some(previous.clone()), Some("the holder was idle".to_string())),
            Takeover::Forced { previous, reason } => (Some(previous.clone()), Some(reason.clone())),
        };
        if previous.is_some() {
            tracing::warn!(by = %p.name, ?previous, ?reason, "control taken over");
        }
        // On disk before the answer: who holds control is evidence. If the
        // journal cannot take it, nobody holds control (nobody can approve).
        if !self.writer.durable(
            Entry::new(EntryKind::ControlTaken, p.name.clone())
                .detail(serde_json::json!({"taken_from": previous, "reason": reason})),
            crate::journal::DURABLE_DEADLINE,
        ) {
            // A holder taking again keeps what it had (and was journalled).
            if !held_already {
                match self.lease.release(p) {
                    Ok(()) => self.events.publish(&Event::Control {
                        holder: None,
                        taken_from: None,
                        reason: Some("the journal could not record the takeover".into()),
                    }),
                    Err(e) => tracing::error!("control could not be given up after a journal failure: {e}"),
                }
            }
            return Err(ConsoleError::Unavailable(
                "the control change could not be journalled".into(),
            ));
        }
        self.events.publish(&Event::Control {
            holder: Some(p.name.clone()),
            taken_from: previous,
            reason,
        });
        Ok(how)
    }

    pub fn release_control(&self, p: &Principal) -> Result<()> {
        self.lease.release(p)?;
        // Releasing cannot make anything move: it stands even if the
        // journal fails (logged by the writer).
        let _ = self.writer.durable(
            Entry::new(EntryKind::ControlReleased, p.name.clone()),
            crate::journal::DURABLE_DEADLINE,
        );
        self.events.publish(&Event::Control {
            holder: None,
            taken_from: None,
            reason: None,
        });
        Ok(())
    }

    pub fn control_holder(&self) -> Option<String> {
        self.lease.holder()
    }

    /// A single-use WebSocket ticket for `p`.
    pub fn ws_ticket(&self, p: &Principal) -> String {
        self.tickets.issue(p)
    }

    /// Whether a page from `origin` may open the WebSocket of the console
    /// reached as `host`: one of the configured origins, or, with none
    /// configured, the console's own host.
    pub fn origin_allowed(&self, origin: &str, host: &str) -> bool {
        self.origin_matches(origin, host, false)
    }

    /// The same for the e-stop's own listener, on another port of the
    /// console's host: with no origins configured, any port of `host`.
    pub fn origin_allowed_any_port(&self, origin: &str, host: &str) -> bool {
        self.origin_matches(origin, host, true)
    }

    fn origin_matches(&self, origin: &str, host: &str, any_port: bool) -> bool {
        if !self.allowed_origins.is_empty() {
            return self
                .allowed_origins
                .contains(&origin.trim_end_matches('/').to_ascii_lowercase());
        }
        let (origin_host, host) = (origin_host(origin), host.to_ascii_lowercase());
        let name = |h: &str| {
            if any_port {
                host_name(h).to_string()
            } else {
                h.to_string()
            }
        };
        !host.is_empty() && name(&origin_host) == name(&host)
    }

    /// The caller behind a WebSocket ticket (spent by this call).
    pub fn redeem_ticket(&self, ticket: &str) -> Option<Principal> {
        self.tickets.redeem(ticket)
    }

    /// Records an authenticated write through the API (off the caller's
    /// thread). `route` is the route it matched (`None`: no route, and so
    /// no session either); the path is kept to [`MAX_AUDIT_PATH_CHARS`].
    /// Past a caller's rate, or with the queue full, it is counted instead.
    pub fn audit(&self, who: &Principal, method: &str, path: &str, route: Option<&str>, status: u16) {
        if !self.audit_allowed(&who.name) {
            self.audit_dropped.fetch_add(1, Ordering::Relaxed);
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
            self.audit_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// A token bucket per caller: [`AUDIT_BURST`] at once, then
    /// [`AUDIT_RATE_PER_S`].
    fn audit_allowed(&self, who: &str) -> bool {
        let now = Instant::now();
        let mut budgets = lock(&self.audit_budget);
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

    /// Audit entries not logged since start (over a caller's rate, or the
    /// journal's queue full).
    pub fn audit_dropped(&self) -> u64 {
        self.audit_dropped.load(Ordering::Relaxed)
    }
}
