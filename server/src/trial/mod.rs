//! Executing one trial on a robot link while recording motion capture, and
//! the wall-clock pacing of the control loop.

mod executor;
mod outcome;
mod pacing;
mod realtime;
mod samples;
mod stop;

pub use executor::{ExecOptions, LiveSample, TrialPlan, run_trial, run_trial_into};
pub use outcome::{Fault, StopCause, TrialOutcome, TrialRecord};
pub use pacing::{FreeRunning, Pacer, Pacing, RealTime};
pub use realtime::{RealtimeRequest, RealtimeStatus, bulk_priority, enter_realtime};
pub use samples::{MAX_FRAMES_PER_SAMPLE, QueuedFrame, QueuedSample, SampleConsumer, SampleProducer, sample_queue};
pub use stop::StopRequest;
