//! The `Access` component: who may do what. It owns the tokens, the
//! single-use WebSocket tickets, the control lease and the audit log's
//! writing. Locks: the lease's and the tickets' own mutexes, each held for
//! a lookup; the journal is written by its writer thread, never here.

use crate::access::{ControlLease, Principal, Takeover, Tickets, TokenStore};
use crate::error::ConsoleError;
use crate::events::{Event, EventBus};
use crate::journal::{Entry, EntryKind, JournalWriter};

type Result<T> = std::result::Result<T, ConsoleError>;

pub struct Access {
    tokens: TokenStore,
    tickets: Tickets,
    lease: ControlLease,
    writer: JournalWriter,
    events: EventBus,
}

impl Access {
    pub fn new(tokens: TokenStore, lease: ControlLease, writer: JournalWriter, events: EventBus) -> Access {
        Access {
            tokens,
            tickets: Tickets::default(),
            lease,
            writer,
            events,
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
        let how = self.lease.take(p, force)?;
        let (previous, reason) = match &how {
            Takeover::Free => (None, None),
            Takeover::FromIdle { previous } => (Some(previous.clone()), Some("the holder was idle".to_string())),
            Takeover::Forced { previous, reason } => (Some(previous.clone()), Some(reason.clone())),
        };
        if previous.is_some() {
            tracing::warn!(by = %p.name, ?previous, ?reason, "control taken over");
        }
        self.writer.later(
            Entry::new(EntryKind::ControlTaken, p.name.clone())
                .detail(serde_json::json!({"taken_from": previous, "reason": reason})),
        );
        self.events.publish(&Event::Control {
            holder: Some(p.name.clone()),
            taken_from: previous,
            reason,
        });
        Ok(how)
    }

    pub fn release_control(&self, p: &Principal) -> Result<()> {
        self.lease.release(p)?;
        self.writer
            .later(Entry::new(EntryKind::ControlReleased, p.name.clone()));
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

    /// The caller behind a WebSocket ticket (spent by this call).
    pub fn redeem_ticket(&self, ticket: &str) -> Option<Principal> {
        self.tickets.redeem(ticket)
    }

    /// Records an authenticated write through the API (off the caller's thread).
    pub fn audit(&self, who: &Principal, method: &str, path: &str, status: u16) {
        // `/api/sessions/{id}/…` belongs to that session.
        let session = path
            .strip_prefix("/api/sessions/")
            .and_then(|rest| rest.split('/').next())
            .and_then(|id| id.parse::<u64>().ok());
        let mut entry = Entry::new(EntryKind::Audit, who.name.clone()).detail(serde_json::json!({
            "method": method, "path": path, "status": status, "role": who.role,
        }));
        entry.session = session;
        self.writer.later(entry);
    }
}
