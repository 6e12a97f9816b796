//! Recordings to calibration samples.

use std::path::{Path, PathBuf};

use ilc_core::calibration::CalibrationSample;
use ilc_core::kinematics::RobotModel;

use super::error::CalibrationError;
use crate::recording::read_trial;

/// The most samples taken from one recording: neighbouring samples at
/// 120 Hz carry nearly the same information, and the solve's cost grows
/// with the count.
pub const MAX_SAMPLES_PER_RECORDING: usize = 2000;

/// The samples of one recording.
#[derive(Debug, Clone)]
pub struct RecordingSamples {
    pub path: PathBuf,
    /// The task it recorded, when its metadata says.
    pub task: Option<String>,
    pub samples: Vec<CalibrationSample>,
    /// Samples of the recording with a tool pose (before thinning).
    pub tracked: usize,
}

/// Reads `paths` (trial MCAPs) and takes up to `per_recording` evenly
/// spread samples with a tool pose from each. Recordings of another joint
/// set are refused, naming the file.
pub fn load_samples(
    model: &RobotModel,
    paths: &[PathBuf],
    per_recording: usize,
) -> Result<Vec<RecordingSamples>, CalibrationError> {
    let names: Vec<String> = model.joint_names().map(String::from).collect();
    let per_recording = per_recording.clamp(1, MAX_SAMPLES_PER_RECORDING);
    let mut out = Vec::new();
    for (i, path) in paths.iter().enumerate() {
        let trial = read_trial(path)?;
        if trial.joint_names != names {
            return Err(CalibrationError::OtherJoints {
                path: path.clone(),
                recorded: trial.joint_names,
                config: names,
            });
        }
        let tracked: Vec<usize> = (0..trial.measured_joints.len())
            .filter(|&j| trial.tool[j].is_some())
            .collect();
        let stride = tracked.len().div_ceil(per_recording).max(1);
        let samples = tracked
            .iter()
            .step_by(stride)
            .map(|&j| CalibrationSample {
                trial: i,
                joints: trial.measured_joints[j].clone(),
                measured: trial.tool[j].expect("tracked"),
            })
            .collect();
        out.push(RecordingSamples {
            path: path.clone(),
            task: trial.metadata.get("task").cloned().map(|t| task_label(&t)),
            samples,
            tracked: tracked.len(),
        });
    }
    Ok(out)
}

/// `lemniscate`, or a task file's name without its folder.
fn task_label(task: &str) -> String {
    Path::new(task)
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_else(|| task.to_string())
}
