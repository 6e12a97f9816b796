//! Why a config could not be loaded.

use std::path::PathBuf;

use ilc_core::kinematics::ModelError;

/// Why a config could not be loaded. Messages name the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Model { path: PathBuf, source: ModelError },
    /// A setting outside its bounds, named by its key.
    #[error("{path}: {source}")]
    Setting {
        path: PathBuf,
        source: crate::bad_setting::BadSetting,
    },
    #[error("{path}: [ik] {message}")]
    Ik { path: PathBuf, message: String },
}
