//! Tracking errors and the paper's error metric, eq. (5).

use nalgebra::Vector6;

use crate::kinematics::{Pose, pose_error};

/// `e(j) = X_ref(j) − X_act(j)` with the product's pose error.
pub fn tracking_errors(reference: &[Pose], measured: &[Pose]) -> Vec<Vector6<f64>> {
    reference.iter().zip(measured).map(|(r, m)| pose_error(r, m)).collect()
}

/// Eq. (5): `(1/n_j) Σ_j Σ_k e_k(j)²`, metres and radians mixed as in the paper.
pub fn e_norm(errors: &[Vector6<f64>]) -> f64 {
    if errors.is_empty() {
        return 0.0;
    }
    errors.iter().map(|e| e.norm_squared()).sum::<f64>() / errors.len() as f64
}

/// What a trial is judged by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialMetrics {
    pub e_norm: f64,
    /// Largest Euclidean position error over the trial (m).
    pub max_position_error_m: f64,
    /// Largest orientation error angle over the trial (rad).
    pub max_orientation_error_rad: f64,
}

impl TrialMetrics {
    pub fn from_errors(errors: &[Vector6<f64>]) -> TrialMetrics {
        let mut p: f64 = 0.0;
        let mut r: f64 = 0.0;
        for e in errors {
            p = p.max(e.fixed_rows::<3>(0).norm());
            r = r.max(e.fixed_rows::<3>(3).norm());
        }
        TrialMetrics {
            e_norm: e_norm(errors),
            max_position_error_m: p,
            max_orientation_error_rad: r,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn e_norm_is_mean_of_squared_components() {
        let e = [Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 2.0), Vector6::zeros()];
        assert_eq!(e_norm(&e), 2.5);
        let m = TrialMetrics::from_errors(&e);
        assert_eq!((m.max_position_error_m, m.max_orientation_error_rad), (1.0, 2.0));
    }
}
