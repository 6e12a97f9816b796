//! The console's clocks: the monotonic one, shared by every real-time
//! adapter so that robot states and mocap frames share one timeline, and the
//! wall clock that records and journals are stamped with.

mod pacing;

pub use pacing::{FreeRunning, Pacer, Pacing, RealTime};

use std::sync::OnceLock;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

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

/// The wall clock in nanoseconds since the Unix epoch (0 before it).
pub fn unix_ns_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// The wall clock in seconds since the Unix epoch.
pub fn unix_s_now() -> f64 {
    unix_ns_now() as f64 / 1e9
}
