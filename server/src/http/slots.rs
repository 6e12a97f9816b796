//! Places bounded per caller and overall (streaming downloads, open
//! sockets): taken at once or refused, never waited for, and given back
//! when the holder drops its [`Slot`]. Counted per process.

use std::collections::HashMap;
use std::sync::Mutex;

use axum::http::StatusCode;

use super::error::ApiError;
use crate::access::Principal;
use crate::sync::lock;

/// One kind of place and its bounds.
pub struct Slots {
    /// What the places are, for refusals ("downloads", "sockets").
    what: &'static str,
    /// The code of a refusal past one caller's share.
    code: &'static str,
    per_caller: usize,
    total: usize,
    /// Places held, by caller (a token's name); callers at 0 are removed.
    held: Mutex<Option<HashMap<String, usize>>>,
}

/// A place held; given back on drop.
pub struct Slot {
    slots: &'static Slots,
    caller: String,
}

impl Slots {
    pub const fn new(what: &'static str, code: &'static str, per_caller: usize, total: usize) -> Slots {
        Slots {
            what,
            code,
            per_caller,
            total,
            held: Mutex::new(None),
        }
    }

    /// A place for `p`, or 429 (this caller has its share) or 503 (every
    /// caller together has the total).
    pub fn take(&'static self, p: &Principal) -> Result<Slot, ApiError> {
        let mut held = lock(&self.held);
        let held = held.get_or_insert_with(HashMap::new);
        if held.get(&p.name).copied().unwrap_or(0) >= self.per_caller {
            return Err(ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                self.code,
                format!(
                    "{} {} of yours are open; wait for one to end",
                    self.per_caller, self.what
                ),
            ));
        }
        if held.values().sum::<usize>() >= self.total {
            return Err(ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "busy",
                format!("{} {} are open; retry in a moment", self.total, self.what),
            ));
        }
        *held.entry(p.name.clone()).or_default() += 1;
        Ok(Slot {
            slots: self,
            caller: p.name.clone(),
        })
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        if let Some(held) = lock(&self.slots.held).as_mut()
            && let Some(n) = held.get_mut(&self.caller)
        {
            *n -= 1;
            if *n == 0 {
                held.remove(&self.caller);
            }
        }
    }
}
