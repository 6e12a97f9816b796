//! Recording trials: MCAP files that Foxglove opens directly, written while
//! the trial runs and recovered after a crash, and the per-trial data files
//! replay reads.

mod live;
mod read;
mod recovery;
pub mod schemas;
mod store;

pub use live::{
    FLUSH_INTERVAL, LiveRecording, LogLevel, LogLine, OpenRecording, RecordedRobot, RecordingFile, RecordingHeader,
    RecordingTail, open_file, sample_unix_ns, settings_metadata, write_finished_trial,
};
pub use read::{
    MAX_RECORDED_SAMPLES, MAX_RECORDING_BYTES, MAX_RECORDINGS, ReadError, RecordedTrial, find_recordings, read_trial,
};
pub use recovery::{Recovered, recover};
pub use store::{SessionStore, StoreError, TrialData, write_atomic};

/// Why a recording could not be written or recovered.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Mcap {
        path: std::path::PathBuf,
        #[source]
        source: mcap::McapError,
    },
    #[error("{}: the recorder thread panicked", .0.display())]
    Panicked(std::path::PathBuf),
}

impl RecordingError {
    fn io(path: &std::path::Path, source: std::io::Error) -> RecordingError {
        RecordingError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    fn mcap(path: &std::path::Path, source: mcap::McapError) -> RecordingError {
        RecordingError::Mcap {
            path: path.to_path_buf(),
            source,
        }
    }
}

impl From<RecordingError> for crate::error::ConsoleError {
    fn from(e: RecordingError) -> Self {
        crate::error::ConsoleError::Storage(e.to_string())
    }
}
