//! Custom trajectories: timed poses, validated and resampled to the control rate.

use super::Trajectory;
use crate::kinematics::Pose;

/// One row of a custom trajectory file.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedPose {
    pub time_s: f64,
    pub pose: Pose,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    #[error("a trajectory needs at least two poses, got {0}")]
    TooShort(usize),
    #[error("time must increase strictly: row {row} has t = {time_s} after {previous_s}")]
    NonMonotonic { row: usize, time_s: f64, previous_s: f64 },
    #[error("time of row {row} is not finite")]
    NonFinite { row: usize },
    #[error("sample rate must be finite and > 0, got {0}")]
    BadRate(f64),
}

/// Resamples to `rate_hz` from the first to the last time: positions
/// linearly, orientations by slerp. Rows are 1-based in errors, as in files.
pub fn resample(points: &[TimedPose], rate_hz: f64) -> Result<Trajectory, TrajectoryError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(TrajectoryError::BadRate(rate_hz));
    }
    if points.len() < 2 {
        return Err(TrajectoryError::TooShort(points.len()));
    }
    for (i, p) in points.iter().enumerate() {
        if !p.time_s.is_finite() {
            return Err(TrajectoryError::NonFinite { row: i + 1 });
        }
        if i > 0 && p.time_s <= points[i - 1].time_s {
            return Err(TrajectoryError::NonMonotonic {
                row: i + 1,
                time_s: p.time_s,
                previous_s: points[i - 1].time_s,
            });
        }
    }
    let t0 = points[0].time_s;
    let duration = points[points.len() - 1].time_s - t0;
    let n = (duration * rate_hz).floor() as usize + 1;
    let mut poses = Vec::with_capacity(n);
    let mut seg = 0;
    for j in 0..n {
        let t = t0 + j as f64 / rate_hz;
        while seg + 2 < points.len() && points[seg + 1].time_s < t {
            seg += 1;
        }
        let (a, b) = (&points[seg], &points[seg + 1]);
        let u = ((t - a.time_s) / (b.time_s - a.time_s)).clamp(0.0, 1.0);
        poses.push(a.pose.lerp_slerp(&b.pose, u));
    }
    Ok(Trajectory {
        sample_period_s: 1.0 / rate_hz,
        poses,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::pose_from_xyz_rpy;

    #[test]
    fn resamples_linearly_and_refuses_bad_time() {
        let p = |t: f64, x: f64, yaw: f64| TimedPose {
            time_s: t,
            pose: pose_from_xyz_rpy([x, 0.0, 1.0], [0.0, 0.0, yaw]),
        };
        let tr = resample(&[p(0.0, 0.0, 0.0), p(1.0, 1.0, 0.5), p(2.0, 1.0, 0.5)], 10.0).unwrap();
        assert_eq!(tr.len(), 21);
        assert!((tr.poses[5].translation.x - 0.5).abs() < 1e-12);
        assert!((tr.poses[5].rotation.euler_angles().2 - 0.25).abs() < 1e-12);
        assert!((tr.poses[20].translation.x - 1.0).abs() < 1e-12);
        assert_eq!(
            resample(&[p(0.0, 0.0, 0.0), p(0.0, 1.0, 0.0)], 10.0),
            Err(TrajectoryError::NonMonotonic {
                row: 2,
                time_s: 0.0,
                previous_s: 0.0
            })
        );
        assert_eq!(resample(&[p(0.0, 0.0, 0.0)], 10.0), Err(TrajectoryError::TooShort(1)));
    }
}
