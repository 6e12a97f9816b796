//! Recording trials: MCAP files that Foxglove opens directly, written while
//! the trial runs and recovered after a crash, and the per-trial data files
//! replay reads.

mod live;
mod read;
pub mod schemas;
mod store;

pub use live::{
    FLUSH_INTERVAL, LiveRecording, LogLevel, LogLine, OpenRecording, RecordedRobot, RecordingFile, RecordingHeader,
    RecordingTail, Recovered, open_file, recover, sample_unix_ns, settings_metadata, write_finished_trial,
};
pub use read::{
    MAX_RECORDED_SAMPLES, MAX_RECORDING_BYTES, MAX_RECORDINGS, ReadError, RecordedTrial, find_recordings, read_trial,
};
pub use store::{SessionStore, StoreError, TrialData, write_atomic};
