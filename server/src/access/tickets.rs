//! Short-lived, single-use WebSocket tickets. Browsers cannot set headers on
//! a WebSocket, and a bearer token in a URL ends up in logs and histories;
//! a ticket from an authenticated `POST` is worth one connection, for a few
//! seconds.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use super::tokens::{Principal, generate_token};

/// How long a ticket may wait for its connection.
pub const TICKET_LIFETIME: Duration = Duration::from_secs(30);
/// Unused tickets kept at most…
const MAX_OUTSTANDING: usize = 1024;
/// …and per caller (its oldest goes first, so nobody evicts another's).
pub const MAX_TICKETS_PER_CALLER: usize = 32;

/// What a ticket opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum TicketPurpose {
    /// The console's own events (`/api/ws`) or Foxglove.
    Events,
    /// Foxglove's live view only: a link handed to another app opens
    /// nothing else.
    Foxglove,
}

/// What a ticket's holder signed in with: what an open socket is checked
/// against again.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Credential {
    /// A bearer token (configured, environment, generated or `token add`),
    /// by its SHA-256: a token removed and added again under the same name
    /// is another token, and the old one's sockets end.
    Token { sha256: String },
    /// A sign-in: its cookie's SHA-256 (the socket ends with the sign-in:
    /// signed out, past its lifetime) and the password generation.
    SignIn { cookie_sha256: String, generation: i64 },
    /// A sign-on proxy's header.
    Proxy,
}

impl Credential {
    /// By what kind of credential.
    pub fn via(&self) -> Via {
        match self {
            Credential::Token { .. } => Via::Token,
            Credential::SignIn { .. } => Via::SignIn,
            Credential::Proxy => Via::Proxy,
        }
    }
}

/// By what a caller was recognised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Via {
    Token,
    SignIn,
    Proxy,
}

struct Open {
    principal: Principal,
    credential: Credential,
    purpose: TicketPurpose,
    at: Instant,
}

#[derive(Default)]
pub struct Tickets {
    open: Mutex<HashMap<String, Open>>,
}

impl Tickets {
    /// A new ticket for `p`.
    pub fn issue(&self, p: &Principal, credential: Credential, purpose: TicketPurpose) -> String {
        let ticket = generate_token();
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        open.retain(|_, o| o.at.elapsed() < TICKET_LIFETIME);
        let oldest = |open: &HashMap<String, Open>, mine: bool| {
            open.iter()
                .filter(|(_, o)| !mine || o.principal.name == p.name)
                .min_by_key(|(_, o)| o.at)
                .map(|(k, _)| k.clone())
        };
        if open.values().filter(|o| o.principal.name == p.name).count() >= MAX_TICKETS_PER_CALLER
            && let Some(k) = oldest(&open, true)
        {
            open.remove(&k);
        }
        if open.len() >= MAX_OUTSTANDING
            && let Some(k) = oldest(&open, false)
        {
            // A flood from many callers cannot grow this without bound.
            open.remove(&k);
        }
        open.insert(
            ticket.clone(),
            Open {
                principal: p.clone(),
                credential,
                purpose,
                at: Instant::now(),
            },
        );
        ticket
    }

    /// Spends `ticket` if it opens `what`: its principal, once, within its
    /// lifetime. A ticket for something else is spent too.
    pub fn redeem(&self, ticket: &str, what: TicketPurpose) -> Option<(Principal, Credential)> {
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        let o = open.remove(ticket)?;
        let opens = o.purpose == what || (o.purpose == TicketPurpose::Events && what == TicketPurpose::Foxglove);
        (o.at.elapsed() < TICKET_LIFETIME && opens).then_some((o.principal, o.credential))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl Credential {
        fn token() -> Credential {
            Credential::Token { sha256: "t".into() }
        }
    }
    use crate::access::Role;

    #[test]
    fn a_ticket_works_once() {
        let t = Tickets::default();
        let p = Principal {
            name: "v".into(),
            role: Role::Viewer,
        };
        let k = t.issue(&p, Credential::token(), TicketPurpose::Events);
        assert_eq!(
            t.redeem(&k, TicketPurpose::Events),
            Some((p.clone(), Credential::token()))
        );
        assert_eq!(t.redeem(&k, TicketPurpose::Events), None);
        assert_eq!(t.redeem("made-up", TicketPurpose::Events), None);
        // A Foxglove ticket opens Foxglove only; an events ticket both.
        let f = t.issue(&p, Credential::token(), TicketPurpose::Foxglove);
        assert_eq!(t.redeem(&f, TicketPurpose::Events), None);
        let f = t.issue(&p, Credential::token(), TicketPurpose::Foxglove);
        assert_eq!(
            t.redeem(&f, TicketPurpose::Foxglove),
            Some((p.clone(), Credential::token()))
        );
        let e = t.issue(&p, Credential::token(), TicketPurpose::Events);
        assert_eq!(
            t.redeem(&e, TicketPurpose::Foxglove),
            Some((p.clone(), Credential::token()))
        );
        // One caller's flood evicts only its own.
        let other = Principal {
            name: "w".into(),
            role: Role::Viewer,
        };
        let kept = t.issue(&other, Credential::token(), TicketPurpose::Events);
        for _ in 0..2 * MAX_TICKETS_PER_CALLER {
            t.issue(&p, Credential::token(), TicketPurpose::Events);
        }
        assert_eq!(
            t.redeem(&kept, TicketPurpose::Events),
            Some((other, Credential::token()))
        );
    }
}
