//! The figure eight of the writing task and the straight line of the glass task.

use std::f64::consts::PI;

use nalgebra::{Translation3, UnitQuaternion, Vector3};

use super::Trajectory;
use crate::kinematics::Pose;

/// Minimum-jerk time scaling `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` on τ ∈ [0, 1].
pub fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

fn sample_count(duration_s: f64, rate_hz: f64) -> usize {
    (duration_s * rate_hz).round() as usize + 1
}

/// Writing task: a lemniscate of Gerono in the vertical drawing plane in
/// front of the robot (the plane normal is the base x axis), drawn once.
#[derive(Debug, Clone, PartialEq)]
pub struct LemniscateTask {
    /// Centre of the figure (m, base frame).
    pub centre_m: Vector3<f64>,
    /// Tool orientation held throughout (the pen).
    pub orientation: UnitQuaternion<f64>,
    /// Full width (along y) and height (along z) of the figure (m).
    pub width_m: f64,
    pub height_m: f64,
    pub duration_s: f64,
}

impl LemniscateTask {
    pub fn trajectory(&self, rate_hz: f64) -> Trajectory {
        let n = sample_count(self.duration_s, rate_hz);
        let poses = (0..n)
            .map(|j| {
                let phi = 2.0 * PI * minimum_jerk(j as f64 / (n - 1) as f64);
                let offset = Vector3::new(
                    0.0,
                    0.5 * self.width_m * phi.sin(),
                    0.5 * self.height_m * (2.0 * phi).sin(),
                );
                Pose::from_parts(Translation3::from(self.centre_m + offset), self.orientation)
            })
            .collect();
        Trajectory {
            sample_period_s: 1.0 / rate_hz,
            poses,
        }
    }
}

/// Glass task: a straight line at constant height and orientation, reaching
/// out from `start_m` to `end_m`.
#[derive(Debug, Clone, PartialEq)]
pub struct GlassTask {
    pub start_m: Vector3<f64>,
    pub end_m: Vector3<f64>,
    /// Orientation held throughout (the glass stays level).
    pub orientation: UnitQuaternion<f64>,
    pub duration_s: f64,
}

impl GlassTask {
    pub fn trajectory(&self, rate_hz: f64) -> Trajectory {
        let n = sample_count(self.duration_s, rate_hz);
        let poses = (0..n)
            .map(|j| {
                let s = minimum_jerk(j as f64 / (n - 1) as f64);
                Pose::from_parts(Translation3::from(self.start_m.lerp(&self.end_m, s)), self.orientation)
            })
            .collect();
        Trajectory {
            sample_period_s: 1.0 / rate_hz,
            poses,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimum_jerk_is_rest_to_rest() {
        assert_eq!(minimum_jerk(0.0), 0.0);
        assert_eq!(minimum_jerk(1.0), 1.0);
        let h = 1e-6;
        for tau in [0.0 + h, 1.0 - h] {
            let v = (minimum_jerk(tau + h) - minimum_jerk(tau - h)) / (2.0 * h);
            assert!(v.abs() < 1e-4, "{v}");
        }
    }

    #[test]
    fn lemniscate_spans_its_size_and_closes() {
        let task = LemniscateTask {
            centre_m: Vector3::new(0.6, -0.2, 1.2),
            orientation: UnitQuaternion::identity(),
            width_m: 0.3,
            height_m: 0.15,
            duration_s: 10.0,
        };
        let t = task.trajectory(120.0);
        assert_eq!(t.len(), 1201);
        assert!((t.duration_s() - 10.0).abs() < 1e-12);
        let ys: Vec<f64> = t.poses.iter().map(|p| p.translation.y).collect();
        let zs: Vec<f64> = t.poses.iter().map(|p| p.translation.z).collect();
        let span = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min);
        assert!((span(&ys) - 0.3).abs() < 1e-4);
        assert!((span(&zs) - 0.15).abs() < 1e-4);
        assert!((t.poses[0].translation.vector - t.poses[1200].translation.vector).norm() < 1e-12);
        assert!(t.poses.iter().all(|p| (p.translation.x - 0.6).abs() < 1e-15));
    }
}
