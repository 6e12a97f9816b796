//! Message stamps on the console's clock.

use super::msgs::Time;

/// A stamp further than this from the arrival time is not on this clock
/// (unsynchronised clocks, simulated time): the arrival time is used.
pub const MAX_STAMP_SKEW_S: f64 = 1.0;

/// Converts one topic's stamps, saying once when they are off the clock.
#[derive(Debug, Default)]
pub struct StampClock {
    skew_reported: bool,
}

impl StampClock {
    /// `stamp` on the console's clock, given the arrival (`now_s`, console
    /// clock) and the wall clock then: the arrival for a zero stamp (not
    /// filled) or one more than [`MAX_STAMP_SKEW_S`] off.
    pub fn console_s(&mut self, stamp: &Time, now_s: f64, unix_now: f64, topic: &str) -> f64 {
        if stamp.is_zero() {
            return now_s;
        }
        let stamped = stamp.unix_s() - unix_now + now_s;
        if (stamped - now_s).abs() <= MAX_STAMP_SKEW_S {
            return stamped;
        }
        if !self.skew_reported {
            self.skew_reported = true;
            tracing::warn!(
                offset_s = stamped - now_s,
                topic,
                "stamps are off this machine's clock; using arrival times (synchronise the clocks)"
            );
        }
        now_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_and_skewed_stamps_fall_back_to_the_arrival() {
        let mut c = StampClock::default();
        let unix = 1_800_000_000.0;
        assert_eq!(c.console_s(&Time::default(), 5.0, unix, "/t"), 5.0);
        let late = Time::from_unix_s(unix - 0.02);
        assert!((c.console_s(&late, 5.0, unix, "/t") - 4.98).abs() < 1e-6);
        assert_eq!(c.console_s(&Time::from_unix_s(unix - 30.0), 5.0, unix, "/t"), 5.0);
    }
}
