//! Poses and the single pose-error definition of the product.
//!
//! The error is the 6-vector `[p_target - p_actual; log(R_target * R_actualᵀ)]`:
//! position in metres and a rotation vector in radians, both expressed in the
//! robot base frame. It is what the IK bounds element-wise (eq. 2) and what ILC
//! learns on (eq. 6), so there is exactly one function computing it.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6};

/// A rigid pose `base_from_frame`.
pub type Pose = Isometry3<f64>;

/// Why a pose given by numbers was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("pose contains a non-finite number")]
    NotFinite,
    #[error("quaternion is not unit length (norm {norm:.6})")]
    NonUnitQuaternion { norm: f64 },
}

/// How far a quaternion's norm may stray from 1 before it is refused rather
/// than renormalised; six printed decimals stay well inside it.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-4;

/// Builds a pose from a position and an `(x, y, z, w)` quaternion, refusing
/// NaNs and quaternions that are clearly not unit length.
pub fn pose_from_xyz_quat(xyz: [f64; 3], xyzw: [f64; 4]) -> Result<Pose, PoseError> {
    if xyz.iter().chain(xyzw.iter()).any(|v| !v.is_finite()) {
        return Err(PoseError::NotFinite);
    }
    let q = Quaternion::new(xyzw[3], xyzw[0], xyzw[1], xyzw[2]);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(PoseError::NonUnitQuaternion { norm });
    }
    Ok(Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// Builds a pose from a position and URDF-style roll-pitch-yaw (fixed axes X, Y, Z).
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// `target - actual` as `[dx, dy, dz, rx, ry, rz]` in the base frame.
pub fn pose_error(target: &Pose, actual: &Pose) -> Vector6<f64> {
    let dp: Vector3<f64> = target.translation.vector - actual.translation.vector;
    let dr = (target.rotation * actual.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_of_pure_rotation_is_rotation_vector() {
        let a = pose_from_xyz_rpy([0.1, 0.2, 0.3], [0.0, 0.0, 0.0]);
        let b = pose_from_xyz_rpy([0.1, 0.2, 0.3], [0.0, 0.0, 0.25]);
        let e = pose_error(&b, &a);
        assert!(e.fixed_rows::<3>(0).norm() < 1e-15);
        assert!((e[5] - 0.25).abs() < 1e-12);
    }

    #[test]
    fn refuses_bad_quaternions() {
        assert!(matches!(
            pose_from_xyz_quat([0.0; 3], [0.0, 0.0, 0.0, 2.0]),
            Err(PoseError::NonUnitQuaternion { .. })
        ));
        assert_eq!(
            pose_from_xyz_quat([f64::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
            Err(PoseError::NotFinite)
        );
    }
}
