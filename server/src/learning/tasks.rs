//! Resolving a task name or file into a reference trajectory.

use std::path::Path;

use ilc_core::tasks::{Trajectory, resample};

use crate::config::LoadedRobot;
use ilc_formats::csv::parse_timed_poses;

type Result<T> = std::result::Result<T, String>;

/// Resolves `--task` into a reference trajectory and the payload it carries.
pub fn load_task(robot: &LoadedRobot, task: &str, rate_hz: f64) -> Result<(Trajectory, f64)> {
    let tasks = &robot.config.tasks;
    match task {
        "lemniscate" => {
            let t = robot
                .lemniscate
                .as_ref()
                .ok_or_else(|| "the config has no [tasks.lemniscate]".to_string())?;
            Ok((
                t.trajectory(rate_hz),
                tasks.lemniscate.as_ref().map_or(0.0, |c| c.payload_kg),
            ))
        }
        "glass" => {
            let t = robot
                .glass
                .as_ref()
                .ok_or_else(|| "the config has no [tasks.glass]".to_string())?;
            Ok((
                t.trajectory(rate_hz),
                tasks.glass.as_ref().map_or(0.0, |c| c.payload_kg),
            ))
        }
        path => {
            let p = Path::new(path);
            let text = std::fs::read_to_string(p).map_err(|e| format!("--task: cannot read {path}: {e}"))?;
            let points = parse_timed_poses(&text).map_err(|e| format!("{path}: {e}"))?;
            // The server's default bound holds for task files too: resampling
            // a day-long task would take gigabytes.
            let max = crate::config::InputLimits::default().max_task_duration_s;
            if let (Some(a), Some(b)) = (points.first(), points.last()) {
                let span = (b.time_s - a.time_s).abs();
                if span.is_nan() || span > max {
                    return Err(format!("{path}: the task lasts {span} s; at most {max} s is accepted"));
                }
            }
            let trajectory = resample(&points, rate_hz).map_err(|e| format!("{path}: {e}"))?;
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
                .map_err(|e| format!("row {}: {e}", i + 1))?;
            Ok(ilc_core::tasks::TimedPose { time_s: r[0], pose })
        })
        .collect::<Result<Vec<_>>>()?;
    resample(&timed, rate_hz).map_err(|e| e.to_string())
}
