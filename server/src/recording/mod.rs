//! Recording trials: MCAP files that Foxglove opens directly, written while
//! the trial runs and recovered after a crash, and the per-trial data files
//! replay reads.

mod live;
mod schemas;
mod store;

pub use live::{
    FLUSH_INTERVAL, LiveRecording, OpenRecording, RecordingFile, RecordingHeader, RecordingTail, Recovered, open_file,
    recover,
};
pub use store::{SessionStore, StoreError, TrialData, write_atomic};
