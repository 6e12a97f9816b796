//! The console's monotonic clock, shared by every real-time adapter so that
//! robot states and mocap frames share one timeline.

use std::sync::OnceLock;
use std::time::Instant;

fn origin() -> Instant {
    static ORIGIN: OnceLock<Instant> = OnceLock::new();
    *ORIGIN.get_or_init(Instant::now)
}

/// Seconds from the clock's origin to `t`.
pub fn seconds_at(t: Instant) -> f64 {
    t.saturating_duration_since(origin()).as_secs_f64()
}

/// Seconds since the clock's origin.
pub fn now_s() -> f64 {
    seconds_at(Instant::now())
}
