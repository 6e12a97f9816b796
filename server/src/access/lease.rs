//! The control lease: the one operator whose commands the console obeys.
//! Its lock guards one small value and is never held across I/O.
//!
//! A holder who has gone (a closed laptop, a crashed browser) must not lock
//! the robot out: another operator may take over once the holder has been
//! idle for `idle_takeover`, or at once by forcing it with a reason. Either
//! way the caller journals and broadcasts the takeover.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use super::tokens::{Principal, Role};

/// Who holds control after a change, as the console broadcasts it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ControlChange {
    pub holder: Option<String>,
    /// Set when control was taken over from someone.
    pub taken_from: Option<String>,
    pub reason: Option<String>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LeaseError {
    #[error("viewers are read-only; this needs an operator token")]
    NotOperator,
    #[error(
        "{holder} holds control (active {idle_s:.0} s ago); they release it, it becomes free after {takeover_s:.0} s idle, or take it with force and a reason"
    )]
    HeldBy {
        holder: String,
        idle_s: f64,
        takeover_s: f64,
    },
    #[error("nobody holds control; take control first")]
    Vacant,
    #[error("taking control by force needs a reason")]
    NoReason,
}

/// How control changed hands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Takeover {
    /// Nobody held it, or the caller already did.
    Free,
    /// From a holder idle beyond the limit.
    FromIdle { previous: String },
    /// By force, with the caller's reason.
    Forced { previous: String, reason: String },
}

struct Holder {
    principal: Principal,
    last_active: Instant,
}

pub struct ControlLease {
    holder: Mutex<Option<Holder>>,
    idle_takeover: Duration,
}

impl Default for ControlLease {
    fn default() -> Self {
        ControlLease::new(Duration::from_secs(300))
    }
}

impl ControlLease {
    pub fn new(idle_takeover: Duration) -> ControlLease {
        ControlLease {
            holder: Mutex::new(None),
            idle_takeover,
        }
    }

    fn holder_guard(&self) -> std::sync::MutexGuard<'_, Option<Holder>> {
        // The value stays consistent even if a holder of the lock panicked.
        self.holder.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn require_operator(p: &Principal) -> Result<(), LeaseError> {
        if p.role == Role::Operator {
            Ok(())
        } else {
            Err(LeaseError::NotOperator)
        }
    }

    fn held_by(&self, h: &Holder) -> LeaseError {
        LeaseError::HeldBy {
            holder: h.principal.name.clone(),
            idle_s: h.last_active.elapsed().as_secs_f64(),
            takeover_s: self.idle_takeover.as_secs_f64(),
        }
    }

    /// The caller must be an operator holding control; it counts as activity.
    pub fn require(&self, p: &Principal) -> Result<(), LeaseError> {
        Self::require_operator(p)?;
        match &mut *self.holder_guard() {
            Some(h) if h.principal.name == p.name => {
                h.last_active = Instant::now();
                Ok(())
            }
            Some(h) => Err(self.held_by(h)),
            None => Err(LeaseError::Vacant),
        }
    }

    /// Takes control: free, from an idle holder, or by force with a reason.
    pub fn take(&self, p: &Principal, force: Option<&str>) -> Result<Takeover, LeaseError> {
        Self::require_operator(p)?;
        let mut h = self.holder_guard();
        let how = match &*h {
            None => Takeover::Free,
            Some(holder) if holder.principal.name == p.name => Takeover::Free,
            Some(holder) => match force {
                Some(reason) if reason.trim().is_empty() => return Err(LeaseError::NoReason),
                Some(reason) => Takeover::Forced {
                    previous: holder.principal.name.clone(),
                    reason: reason.trim().to_string(),
                },
                None if holder.last_active.elapsed() >= self.idle_takeover => Takeover::FromIdle {
                    previous: holder.principal.name.clone(),
                },
                None => return Err(self.held_by(holder)),
            },
        };
        *h = Some(Holder {
            principal: p.clone(),
            last_active: Instant::now(),
        });
        Ok(how)
    }

    pub fn release(&self, p: &Principal) -> Result<(), LeaseError> {
        self.require(p)?;
        *self.holder_guard() = None;
        Ok(())
    }

    pub fn holder(&self) -> Option<String> {
        self.holder_guard().as_ref().map(|h| h.principal.name.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn op(name: &str) -> Principal {
        Principal {
            name: name.into(),
            role: Role::Operator,
        }
    }

    #[test]
    fn a_stale_holder_is_taken_over_and_a_busy_one_only_by_force() {
        let lease = ControlLease::new(Duration::from_millis(30));
        assert_eq!(lease.take(&op("alice"), None), Ok(Takeover::Free));
        assert!(matches!(lease.take(&op("bob"), None), Err(LeaseError::HeldBy { .. })));
        assert_eq!(lease.take(&op("bob"), Some("  ")), Err(LeaseError::NoReason));
        assert_eq!(
            lease.take(&op("bob"), Some("alice left")),
            Ok(Takeover::Forced {
                previous: "alice".into(),
                reason: "alice left".into()
            })
        );
        assert!(lease.require(&op("alice")).is_err());
        std::thread::sleep(Duration::from_millis(40));
        assert_eq!(
            lease.take(&op("alice"), None),
            Ok(Takeover::FromIdle { previous: "bob".into() })
        );
        assert_eq!(lease.holder().as_deref(), Some("alice"));
    }
}
