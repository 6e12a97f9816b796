//! Recording trials: MCAP files that Foxglove opens directly, and the
//! on-disk session store (atomic manifests plus per-trial data).

mod mcap_writer;
mod store;

pub use mcap_writer::{TrialRecording, write_trial_mcap};
pub use store::{SessionStore, StoreError, TrialData, write_atomic};
