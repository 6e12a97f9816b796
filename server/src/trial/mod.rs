//! Executing one trial on a robot link while recording motion capture.

mod executor;

pub use executor::{
    ExecOptions, FreeRunning, LiveSample, Pacer, RealTime, TrialOutcome, TrialRecord, run_trial, run_trial_observed,
};
