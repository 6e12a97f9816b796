//! Why a calibration could not run or keep its result.

use std::path::PathBuf;

use crate::config::ConfigError;
use crate::recording::{ReadError, StoreError};

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{path}: recorded joints {recorded:?} are not the config's {config:?}")]
    OtherJoints {
        path: PathBuf,
        recorded: Vec<String>,
        config: Vec<String>,
    },
    #[error("calibration: {0}")]
    Solve(#[from] ilc_core::calibration::CalibrationError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{path}: {message}")]
    Toml { path: PathBuf, message: String },
    #[error("the calibrated URDF: {0}")]
    Urdf(#[from] ilc_core::kinematics::ModelError),
    #[error("cannot create {path}: {source}")]
    CreateDir { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Data that cannot calibrate is the request's problem; files that cannot
/// be read or written are storage's.
impl From<CalibrationError> for crate::error::ConsoleError {
    fn from(e: CalibrationError) -> crate::error::ConsoleError {
        use crate::error::ConsoleError;
        match e {
            CalibrationError::Read(_) | CalibrationError::OtherJoints { .. } | CalibrationError::Solve(_) => {
                ConsoleError::Calibration(e.to_string())
            }
            _ => ConsoleError::Storage(e.to_string()),
        }
    }
}
