//! Executing one trial on a robot link while recording motion capture.

mod executor;

pub use executor::{ExecOptions, FreeRunning, Pacer, RealTime, TrialOutcome, TrialRecord, run_trial};
