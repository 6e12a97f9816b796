//! Executing one trial on a robot link while recording motion capture, and
//! the wall-clock pacing of the control loop.

mod executor;
mod pacing;
mod realtime;
mod samples;
mod stop;

pub use executor::{
    ExecOptions, Fault, LiveSample, StopCause, TrialOutcome, TrialPlan, TrialRecord, run_trial, run_trial_into,
};
pub use pacing::{FreeRunning, Pacer, Pacing, RealTime};
pub use realtime::{RealtimeRequest, RealtimeStatus, bulk_priority, enter_realtime};
pub use samples::{MAX_FRAMES_PER_SAMPLE, QueuedFrame, QueuedSample, SampleConsumer, SampleProducer, sample_queue};
pub use stop::StopRequest;
