//! Resolving a task name or file into a reference trajectory.

use std::path::{Path, PathBuf};

use ilc_core::kinematics::PoseError;
use ilc_core::tasks::{Trajectory, TrajectoryError, resample};

use crate::config::LoadedRobot;
use ilc_formats::csv::{CsvError, parse_timed_poses};

type Result<T> = std::result::Result<T, TaskError>;

/// Why a task could not become a reference trajectory.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error("the config has no [tasks.{0}]")]
    NotConfigured(&'static str),
    #[error("--task: cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Csv { path: PathBuf, source: CsvError },
    #[error("{path}: the task lasts {span_s} s; at most {max_s} s is accepted")]
    TooLong { path: PathBuf, span_s: f64, max_s: f64 },
    #[error("row {row}: {source}")]
    Row { row: usize, source: PoseError },
    #[error("{}{source}", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    Trajectory {
        path: Option<PathBuf>,
        source: TrajectoryError,
    },
}

/// Resolves `--task` into a reference trajectory and the payload it carries.
pub fn load_task(robot: &LoadedRobot, task: &str, rate_hz: f64) -> Result<(Trajectory, f64)> {
    let tasks = &robot.config.tasks;
    match task {
        "lemniscate" => {
            let t = robot
                .lemniscate
                .as_ref()
                .ok_or(TaskError::NotConfigured("lemniscate"))?;
            Ok((
                t.trajectory(rate_hz),
                tasks.lemniscate.as_ref().map_or(0.0, |c| c.payload_kg),
            ))
        }
        "glass" => {
            let t = robot.glass.as_ref().ok_or(TaskError::NotConfigured("glass"))?;
            Ok((
                t.trajectory(rate_hz),
                tasks.glass.as_ref().map_or(0.0, |c| c.payload_kg),
            ))
        }
        path => {
            let path = Path::new(path).to_path_buf();
            let text = std::fs::read_to_string(&path).map_err(|source| TaskError::Read {
                path: path.clone(),
                source,
            })?;
            let points = parse_timed_poses(&text).map_err(|source| TaskError::Csv {
                path: path.clone(),
                source,
            })?;
            // The server's default bound holds for task files too: resampling
            // a day-long task would take gigabytes.
            let max = crate::config::InputLimits::default().max_task_duration_s;
            if let (Some(a), Some(b)) = (points.first(), points.last()) {
                let span = (b.time_s - a.time_s).abs();
                if span.is_nan() || span > max {
                    return Err(TaskError::TooLong {
                        path,
                        span_s: span,
                        max_s: max,
                    });
                }
            }
            let trajectory = resample(&points, rate_hz).map_err(|source| TaskError::Trajectory {
                path: Some(path),
                source,
            })?;
            Ok((trajectory, 0.0))
        }
    }
}

/// A custom task from timed-pose rows `[t, x, y, z, qx, qy, qz, qw]`.
pub fn custom_task(points: &[[f64; 8]], rate_hz: f64) -> Result<Trajectory> {
    let timed = points
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let pose = ilc_core::kinematics::pose_from_xyz_quat([r[1], r[2], r[3]], [r[4], r[5], r[6], r[7]])
                .map_err(|source| TaskError::Row { row: i + 1, source })?;
            Ok(ilc_core::tasks::TimedPose { time_s: r[0], pose })
        })
        .collect::<Result<Vec<_>>>()?;
    resample(&timed, rate_hz).map_err(|source| TaskError::Trajectory { path: None, source })
}
