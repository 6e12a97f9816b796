//! Executing one trial on a robot link while recording motion capture, and
//! the wall-clock pacing of the control loop.

mod executor;
mod pacing;
mod realtime;

pub use executor::{
    ExecOptions, Fault, LiveSample, StopCause, TrialOutcome, TrialPlan, TrialRecord, run_trial, run_trial_into,
    unix_ns_now,
};
pub use pacing::{FreeRunning, Pacer, Pacing, RealTime};
pub use realtime::{RealtimeRequest, RealtimeStatus, bulk_priority, enter_realtime};
