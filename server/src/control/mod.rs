//! The robot side of the console: the control thread (`runner`, which alone
//! owns the link and the mocap), the hardware it drives (`hardware`), the
//! e-stop latch and stop requests (`interlock`, atomics only), the
//! one-trial-at-a-time token (`activity`), and the executor that runs one
//! trial on the link while recording motion capture (`executor`), with its
//! samples, outcomes and real-time scheduling. `Control` (`component`) is
//! the component the console front holds.

mod activity;
mod component;
mod error;
mod executor;
mod hardware;
mod interlock;
mod outcome;
mod realtime;
mod runner;
mod samples;
mod stop;

pub use activity::ActivityToken;
pub use component::Control;
pub use error::ControlError;
pub use executor::{ExecOptions, LiveSample, TrialPlan, run_trial, run_trial_into};
pub use hardware::{Hardware, HardwareStatus};
pub use outcome::{Fault, StopCause, TrialOutcome, TrialRecord};
pub use realtime::{RealtimeRequest, RealtimeStatus, bulk_priority, enter_realtime};
pub use runner::TrialJob;
pub use samples::{MAX_FRAMES_PER_SAMPLE, QueuedFrame, QueuedSample, SampleConsumer, SampleProducer, sample_queue};
pub use stop::StopRequest;
