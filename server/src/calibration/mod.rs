//! Calibration from recorded trials: every trial's MCAP is calibration
//! data. [`data`] turns recordings into samples, [`run`] calibrates with
//! `ilc-core` and checks the result on held-out recordings, [`output`]
//! writes the calibrated robot config, URDF, JSON and HTML report.
//! `Models` (`models/`) is the console's component: the calibrated models
//! kept in the data folder and the one new sessions use.

mod data;
mod error;
mod models;
mod output;
mod run;

pub use data::{MAX_SAMPLES_PER_RECORDING, RecordingSamples, load_samples};
pub use error::CalibrationError;
pub use models::{MAX_CALIBRATION_SESSIONS, MAX_CALIBRATION_TRIALS, ModelView, Models, ModelsView};
pub use output::{CalibrationFiles, write_outputs};
pub use run::{CalibrationJob, CalibrationOutcome, RecordingUse, run_calibration};
