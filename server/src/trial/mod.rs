//! Executing one trial on a robot link while recording motion capture, and
//! the wall-clock pacing of the control loop.

mod executor;
mod pacing;
mod realtime;

pub use executor::{
    ExecOptions, Fault, LiveSample, StopCause, TrialOutcome, TrialPlan, TrialRecord, run_trial, run_trial_into,
    run_trial_observed, unix_ns_now,
};
pub use pacing::{FreeRunning, Pacer, Pacing, RealTime};
pub use realtime::{RealtimeRequest, RealtimeStatus, enter_realtime};
