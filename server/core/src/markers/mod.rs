//! Rigid-body pose from labeled markers: the least-squares fit (Kabsch /
//! Horn) used for simulated motion capture and for real systems that stream
//! labeled markers instead of rigid bodies.

use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::kinematics::Pose;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("a rigid fit needs at least 3 markers, got {0}")]
    TooFewMarkers(usize),
    #[error("{model} model markers but {measured} measurements")]
    CountMismatch { model: usize, measured: usize },
    #[error("the markers are (nearly) collinear, so the orientation is undetermined")]
    Degenerate,
}

/// Result of a fit: `world_from_body` and the RMS marker residual (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidFit {
    pub world_from_body: Pose,
    pub rms_residual_m: f64,
}

/// Finds `world_from_body` minimising Σ |T·body_i − world_i|².
pub fn fit_rigid(body: &[Vector3<f64>], world: &[Vector3<f64>]) -> Result<RigidFit, FitError> {
    if body.len() != world.len() {
        return Err(FitError::CountMismatch {
            model: body.len(),
            measured: world.len(),
        });
    }
    if body.len() < 3 {
        return Err(FitError::TooFewMarkers(body.len()));
    }
    let n = body.len() as f64;
    let cb = body.iter().sum::<Vector3<f64>>() / n;
    let cw = world.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (b, w) in body.iter().zip(world) {
        h += (b - cb) * (w - cw).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u.expect("requested"), svd.v_t.expect("requested"));
    let sv = svd.singular_values;
    // Two singular values vanish for collinear markers.
    let mut sorted = [sv[0], sv[1], sv[2]];
    sorted.sort_by(|a, b| b.total_cmp(a));
    if sorted[1] <= 1e-10 * sorted[0].max(1e-30) {
        return Err(FitError::Degenerate);
    }
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = cw - rotation * cb;
    let world_from_body = Pose::from_parts(Translation3::from(t), rotation);
    let sq: f64 = body
        .iter()
        .zip(world)
        .map(|(b, w)| (world_from_body * nalgebra::Point3::from(*b)).coords - w)
        .map(|e| e.norm_squared())
        .sum();
    Ok(RigidFit {
        world_from_body,
        rms_residual_m: (sq / n).sqrt(),
    })
}
