//! The interlock: the e-stop latch and stop requests, as atomics only. The
//! e-stop handler touches nothing else (no lock, no I/O): it sets the latch
//! and wakes the control thread, which sends **hold** within one control
//! period whatever else the console is doing.

use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};

use crate::control::StopRequest;

pub struct Interlock {
    latched: AtomicBool,
    /// The strongest stop requested for the current trial (0: none).
    request: AtomicU8,
    /// Counts trips; the control thread holds once per new trip.
    trips: AtomicU64,
    /// When the newest trip arrived (ns on the console clock).
    tripped_ns: AtomicU64,
    /// When the control thread sent the hold for it (ns on the console clock).
    held_ns: AtomicU64,
    shutting_down: AtomicBool,
    wake: Box<dyn Fn() + Send + Sync>,
}

/// Never 0: 0 means "not yet" in the trip and hold stamps, and the clock's
/// first reading (an e-stop before anything else used it) is 0.
fn clock_ns() -> u64 {
    ((crate::clock::now_s() * 1e9) as u64).max(1)
}

impl Interlock {
    /// `wake` must not block: it nudges the control thread.
    pub fn new(wake: Box<dyn Fn() + Send + Sync>) -> Interlock {
        Interlock {
            latched: AtomicBool::new(false),
            request: AtomicU8::new(0),
            trips: AtomicU64::new(0),
            tripped_ns: AtomicU64::new(0),
            held_ns: AtomicU64::new(0),
            shutting_down: AtomicBool::new(false),
            wake,
        }
    }

    /// Requests a stop. The e-stop and shutdown also latch and make the
    /// control thread hold even with no trial running. True when this call latched it (it was not latched before): one
    /// swap, so two stops at once latch it once.
    pub fn trip(&self, request: StopRequest) -> bool {
        let mut newly_latched = false;
        if request != StopRequest::OperatorAbort {
            newly_latched = !self.latched.swap(true, Ordering::SeqCst);
            if request == StopRequest::Shutdown {
                self.shutting_down.store(true, Ordering::SeqCst);
            }
        }
        // Keep the strongest reason: an e-stop is not downgraded by an abort.
        let _ = self.request.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |old| {
            (old == 0 || request == StopRequest::EmergencyStop).then_some(request.code())
        });
        self.tripped_ns.store(clock_ns(), Ordering::SeqCst);
        self.trips.fetch_add(1, Ordering::SeqCst);
        (self.wake)();
        newly_latched
    }

    /// What the running trial should stop for, if anything (checked every period).
    pub fn stop_requested(&self) -> Option<StopRequest> {
        StopRequest::from_code(self.request.load(Ordering::SeqCst)).or_else(|| {
            self.latched
                .load(Ordering::SeqCst)
                .then_some(StopRequest::EmergencyStop)
        })
    }

    /// A new trial starts with no pending stop request (the latch stays).
    pub fn clear_request(&self) {
        self.request.store(0, Ordering::SeqCst);
    }

    pub fn latched(&self) -> bool {
        self.latched.load(Ordering::SeqCst)
    }

    pub fn shutting_down(&self) -> bool {
        self.shutting_down.load(Ordering::SeqCst)
    }

    pub fn reset(&self) {
        self.latched.store(false, Ordering::SeqCst);
        self.request.store(0, Ordering::SeqCst);
    }

    /// Resets only if no stop was requested since `trips` was read; a stop
    /// racing the reset re-latches after it, so it is never lost.
    pub fn reset_if_trips(&self, trips: u64) -> bool {
        if self.trips() != trips {
            return false;
        }
        self.reset();
        // A trip between the check and the reset: latch again.
        if self.trips() != trips {
            self.latched.store(true, Ordering::SeqCst);
            return false;
        }
        true
    }

    pub fn trips(&self) -> u64 {
        self.trips.load(Ordering::SeqCst)
    }

    /// The control thread reports the hold it sent for the newest trip.
    pub fn note_hold(&self) {
        self.held_ns.store(clock_ns(), Ordering::SeqCst);
    }

    /// From the newest trip to the hold sent for it (ms), once both happened.
    pub fn last_trip_to_hold_ms(&self) -> Option<f64> {
        let (t, h) = (
            self.tripped_ns.load(Ordering::SeqCst),
            self.held_ns.load(Ordering::SeqCst),
        );
        (t > 0 && h >= t).then(|| (h - t) as f64 / 1e6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn the_estop_latches_wakes_and_outranks_an_abort() {
        let woken = Arc::new(AtomicU64::new(0));
        let w = woken.clone();
        let i = Interlock::new(Box::new(move || {
            w.fetch_add(1, Ordering::SeqCst);
        }));
        i.trip(StopRequest::OperatorAbort);
        assert!(!i.latched());
        assert_eq!(i.stop_requested(), Some(StopRequest::OperatorAbort));
        i.trip(StopRequest::EmergencyStop);
        i.trip(StopRequest::OperatorAbort);
        assert_eq!(i.stop_requested(), Some(StopRequest::EmergencyStop));
        assert!(i.latched());
        assert_eq!(woken.load(Ordering::SeqCst), 3);
        i.clear_request();
        assert_eq!(
            i.stop_requested(),
            Some(StopRequest::EmergencyStop),
            "the latch still stops"
        );
        i.reset();
        assert_eq!(i.stop_requested(), None);
        i.note_hold();
        assert!(i.last_trip_to_hold_ms().is_some());
    }
}
