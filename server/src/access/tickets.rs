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
/// Unused tickets kept at most (each authenticated caller may ask for more).
const MAX_OUTSTANDING: usize = 1024;

#[derive(Default)]
pub struct Tickets {
    open: Mutex<HashMap<String, (Principal, Instant)>>,
}

impl Tickets {
    /// A new ticket for `p`.
    pub fn issue(&self, p: &Principal) -> String {
        let ticket = generate_token();
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        open.retain(|_, (_, at)| at.elapsed() < TICKET_LIFETIME);
        if open.len() >= MAX_OUTSTANDING {
            // The oldest goes: a flood of requests cannot grow this without bound.
            if let Some(oldest) = open.iter().min_by_key(|(_, (_, at))| *at).map(|(k, _)| k.clone()) {
                open.remove(&oldest);
            }
        }
        open.insert(ticket.clone(), (p.clone(), Instant::now()));
        ticket
    }

    /// Spends `ticket`: its principal, once, within its lifetime.
    pub fn redeem(&self, ticket: &str) -> Option<Principal> {
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        let (p, at) = open.remove(ticket)?;
        (at.elapsed() < TICKET_LIFETIME).then_some(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::access::Role;

    #[test]
    fn a_ticket_works_once() {
        let t = Tickets::default();
        let p = Principal {
            name: "v".into(),
            role: Role::Viewer,
        };
        let k = t.issue(&p);
        assert_eq!(t.redeem(&k), Some(p));
        assert_eq!(t.redeem(&k), None);
        assert_eq!(t.redeem("made-up"), None);
    }
}
