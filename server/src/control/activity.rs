//! "A trial is on the robot or being booked": one at a time.

use crate::sync::lock;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

#[derive(Default)]
pub struct Activity {
    busy: Mutex<bool>,
    idle: Condvar,
}

/// Held while a trial runs or is booked; its drop (even in a panic, even if
/// the bookkeeping never ran) frees the robot for the next trial.
pub struct ActivityToken(Arc<Activity>);

impl Drop for ActivityToken {
    fn drop(&mut self) {
        *lock(&self.0.busy) = false;
        self.0.idle.notify_all();
    }
}

impl Activity {
    /// The token, or `None` while another trial holds it.
    pub fn begin(self: &Arc<Self>) -> Option<ActivityToken> {
        let mut b = lock(&self.busy);
        if *b {
            return None;
        }
        *b = true;
        Some(ActivityToken(self.clone()))
    }

    pub fn busy(&self) -> bool {
        *lock(&self.busy)
    }

    /// Waits until no token is held; false on timeout.
    pub fn wait_idle(&self, deadline: Duration) -> bool {
        let b = lock(&self.busy);
        let (b, _) = self
            .idle
            .wait_timeout_while(b, deadline, |busy| *busy)
            .unwrap_or_else(|e| e.into_inner());
        !*b
    }
}
