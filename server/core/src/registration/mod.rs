//! Mocap registration from held poses: the hand–eye problem `A_i = X·B_i·Y`.
//!
//! At each held pose `i` the robot's forward kinematics of its measured
//! joints gives `A_i = base_from_tool`, and motion capture gives
//! `B_i = world_from_body` (the rigid body as Motive streams it). The
//! unknowns are `X = base_from_world` (the registration of the mocap world)
//! and `Y = body_from_tool` (where the tool sits on the rigid body).
//!
//! A linear solution (rotations from the null space of the stacked
//! `R_A·R_Z = R_X·R_B` with `Z = Y⁻¹`, then translations by least squares)
//! starts Levenberg–Marquardt on the full pose residual. Outcomes are values:
//! the two transforms, the residual per pose, and how well the poses
//! determine the answer.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::kinematics::{Pose, pose_error};

/// One held pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldPose {
    /// Forward kinematics of the measured joints: `base_from_tool`.
    pub base_from_tool: Pose,
    /// What motion capture streamed: `world_from_body`.
    pub world_from_body: Pose,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    #[error("registration needs at least {needed} held poses, got {got}")]
    TooFewPoses { needed: usize, got: usize },
    #[error(
        "the held poses turn the tool about too few axes (conditioning {condition:.1e}): \
         hold it at orientations that differ about at least two axes by 20° or more"
    )]
    Degenerate { condition: f64 },
    #[error("a held pose contains a non-finite number")]
    NotFinite,
}

/// Least poses that determine both transforms (two independent rotations
/// between them are needed; a third pose makes that likely).
pub const MIN_POSES: usize = 3;

/// Beyond this conditioning of the normal matrix the poses leave some
/// direction of X or Y to the noise (well-spread poses give 10–100).
pub const MAX_CONDITION: f64 = 1e6;

/// The solution and how good it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    pub base_from_world: Pose,
    pub body_from_tool: Pose,
    /// Per pose: |position residual| (m) and |rotation residual| (rad) of `A_i` vs `X·B_i·Y`.
    pub residuals: Vec<(f64, f64)>,
    pub rms_position_m: f64,
    pub rms_rotation_rad: f64,
    /// Condition number of the Gauss–Newton normal matrix at the solution:
    /// large means some direction of X or Y is poorly determined by the poses.
    pub condition: f64,
    pub iterations: usize,
}

/// Estimates `base_from_world` and `body_from_tool` from held poses.
pub fn register(poses: &[HeldPose]) -> Result<Registration, RegistrationError> {
    if poses.len() < MIN_POSES {
        return Err(RegistrationError::TooFewPoses {
            needed: MIN_POSES,
            got: poses.len(),
        });
    }
    let finite = |p: &Pose| {
        p.translation.vector.iter().all(|v| v.is_finite()) && p.rotation.coords.iter().all(|v| v.is_finite())
    };
    if !poses
        .iter()
        .all(|p| finite(&p.base_from_tool) && finite(&p.world_from_body))
    {
        return Err(RegistrationError::NotFinite);
    }
    let (x0, y0) = linear(poses)?;
    let (x, y, iterations) = refine(poses, x0, y0);
    let jac = jacobian(poses, &x, &y);
    let normal = jac.transpose() * &jac;
    let sv = normal.singular_values();
    let (max, min) = (sv.max(), sv.min());
    let condition = if min > 0.0 { max / min } else { f64::INFINITY };
    if !condition.is_finite() || condition > MAX_CONDITION {
        return Err(RegistrationError::Degenerate { condition });
    }
    let residuals: Vec<(f64, f64)> = poses
        .iter()
        .map(|p| {
            let e = pose_error(&p.base_from_tool, &(x * p.world_from_body * y));
            (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm())
        })
        .collect();
    let n = residuals.len() as f64;
    let rms = |f: fn(&(f64, f64)) -> f64| (residuals.iter().map(|r| f(r).powi(2)).sum::<f64>() / n).sqrt();
    Ok(Registration {
        base_from_world: x,
        body_from_tool: y,
        rms_position_m: rms(|r| r.0),
        rms_rotation_rad: rms(|r| r.1),
        residuals,
        condition,
        iterations,
    })
}

fn nearest_rotation(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u.expect("requested"), svd.v_t.expect("requested"));
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r))
}

/// The linear start: `R_A·R_Z = R_X·R_B` stacked (Kronecker form), its null
/// vector split into R_Z and R_X; then `R_A·t_Z + t_A = R_X·t_B + t_X`.
fn linear(poses: &[HeldPose]) -> Result<(Pose, Pose), RegistrationError> {
    let n = poses.len();
    let mut m = DMatrix::<f64>::zeros(9 * n, 18);
    for (i, p) in poses.iter().enumerate() {
        let ra = p.base_from_tool.rotation.to_rotation_matrix().into_inner();
        let rb = p.world_from_body.rotation.to_rotation_matrix().into_inner();
        // Column-major vec: vec(R_A·R_Z) = (I ⊗ R_A)·vec(R_Z), vec(R_X·R_B) = (R_Bᵀ ⊗ I)·vec(R_X).
        for col in 0..3 {
            for row in 0..3 {
                let r = 9 * i + 3 * col + row;
                for k in 0..3 {
                    m[(r, 3 * col + k)] += ra[(row, k)];
                    m[(r, 9 + 3 * k + row)] -= rb[(k, col)];
                }
            }
        }
    }
    let svd = m.svd(false, true);
    let v_t = svd.v_t.expect("requested");
    let sv = &svd.singular_values;
    let mut order: Vec<usize> = (0..sv.len()).collect();
    order.sort_by(|a, b| sv[*a].total_cmp(&sv[*b]));
    // A second (near-)zero singular value: the rotations do not pin the
    // answer. Measurement noise lifts it a little, so "near" is relative:
    // poses turned by well under a degree from each other fall below it.
    let (s1, smax) = (sv[order[1]], sv[order[order.len() - 1]]);
    if s1 <= 0.01 * smax {
        return Err(RegistrationError::Degenerate {
            condition: smax / s1.max(f64::MIN_POSITIVE),
        });
    }
    let null = v_t.row(order[0]).transpose();
    let rz = Matrix3::from_iterator(null.rows(0, 9).iter().copied());
    let rx = Matrix3::from_iterator(null.rows(9, 9).iter().copied());
    // The null vector's sign and scale are free: det(R) must be positive.
    let sign = rx.determinant().signum();
    let (qz, qx) = (nearest_rotation(&(rz * sign)), nearest_rotation(&(rx * sign)));
    // Translations: [R_A, −I]·[t_Z; t_X] = R_X·t_B − t_A.
    let mut a = DMatrix::<f64>::zeros(3 * n, 6);
    let mut b = DVector::<f64>::zeros(3 * n);
    for (i, p) in poses.iter().enumerate() {
        let ra = p.base_from_tool.rotation.to_rotation_matrix().into_inner();
        let rhs = qx * p.world_from_body.translation.vector - p.base_from_tool.translation.vector;
        for r in 0..3 {
            for c in 0..3 {
                a[(3 * i + r, c)] = ra[(r, c)];
            }
            a[(3 * i + r, 3 + r)] = -1.0;
            b[3 * i + r] = rhs[r];
        }
    }
    let t = a
        .svd(true, true)
        .solve(&b, 1e-12)
        .map_err(|_| RegistrationError::Degenerate {
            condition: f64::INFINITY,
        })?;
    let z = Pose::from_parts(Translation3::new(t[0], t[1], t[2]), qz);
    let x = Pose::from_parts(Translation3::new(t[3], t[4], t[5]), qx);
    Ok((x, z.inverse()))
}

/// Applies a 12-vector step: X ← exp(δx)·X (base frame), Y ← Y·exp(δy) (tool frame).
fn step(x: &Pose, y: &Pose, d: &DVector<f64>) -> (Pose, Pose) {
    let twist = |o: usize| {
        Pose::from_parts(
            Translation3::new(d[o], d[o + 1], d[o + 2]),
            UnitQuaternion::from_scaled_axis(Vector3::new(d[o + 3], d[o + 4], d[o + 5])),
        )
    };
    (twist(0) * x, y * twist(6))
}

fn residual(poses: &[HeldPose], x: &Pose, y: &Pose) -> DVector<f64> {
    let mut r = DVector::zeros(6 * poses.len());
    for (i, p) in poses.iter().enumerate() {
        let e: Vector6<f64> = pose_error(&p.base_from_tool, &(x * p.world_from_body * y));
        r.rows_mut(6 * i, 6).copy_from(&e);
    }
    r
}

/// Central differences: 12 parameters and a few poses make this cheap and exact enough.
fn jacobian(poses: &[HeldPose], x: &Pose, y: &Pose) -> DMatrix<f64> {
    let h = 1e-7;
    let mut j = DMatrix::zeros(6 * poses.len(), 12);
    for k in 0..12 {
        let mut d = DVector::zeros(12);
        d[k] = h;
        let (xp, yp) = step(x, y, &d);
        d[k] = -h;
        let (xm, ym) = step(x, y, &d);
        let col = (residual(poses, &xp, &yp) - residual(poses, &xm, &ym)) / (2.0 * h);
        j.set_column(k, &col);
    }
    j
}

fn refine(poses: &[HeldPose], mut x: Pose, mut y: Pose) -> (Pose, Pose, usize) {
    let mut lambda = 1e-6;
    let mut cost = residual(poses, &x, &y).norm_squared();
    let mut iterations = 0;
    for _ in 0..50 {
        iterations += 1;
        let j = jacobian(poses, &x, &y);
        let r = residual(poses, &x, &y);
        let jt = j.transpose();
        let g = &jt * &r;
        let mut improved = false;
        for _ in 0..10 {
            let mut a = &jt * &j;
            for k in 0..12 {
                a[(k, k)] *= 1.0 + lambda;
                a[(k, k)] += lambda * 1e-9;
            }
            let Some(d) = a.cholesky().map(|c| c.solve(&g)) else {
                lambda *= 10.0;
                continue;
            };
            // Gauss–Newton on |r + J·δ|²: δ = −(JᵀJ + λ·diag)⁻¹·Jᵀr.
            let (xn, yn) = step(&x, &y, &(-&d));
            let c = residual(poses, &xn, &yn).norm_squared();
            if c < cost {
                (x, y, cost) = (xn, yn, c);
                lambda = (lambda / 10.0).max(1e-12);
                improved = true;
                if d.norm() < 1e-12 {
                    return (x, y, iterations);
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (x, y, iterations)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::pose_from_xyz_rpy;

    fn poses(x: &Pose, y: &Pose) -> Vec<HeldPose> {
        [
            ([0.4, 0.1, 0.9], [0.0, 0.0, 0.0]),
            ([0.5, -0.2, 1.0], [0.5, 0.0, 0.2]),
            ([0.3, 0.2, 0.8], [0.0, -0.6, 0.4]),
            ([0.45, 0.0, 1.1], [0.3, 0.4, -0.5]),
            ([0.35, -0.1, 0.95], [-0.4, 0.2, 0.9]),
        ]
        .iter()
        .map(|(t, r)| {
            let a = pose_from_xyz_rpy(*t, *r);
            HeldPose {
                base_from_tool: a,
                world_from_body: x.inverse() * a * y.inverse(),
            }
        })
        .collect()
    }

    #[test]
    fn recovers_both_transforms_exactly_from_noise_free_poses() {
        let x = pose_from_xyz_rpy([1.2, -0.4, 0.05], [1.5, 0.0, 0.3]);
        let y = pose_from_xyz_rpy([0.0, 0.02, 0.11], [0.0, 0.2, 0.0]);
        let r = register(&poses(&x, &y)).unwrap();
        let err = |a: &Pose, b: &Pose| pose_error(a, b).norm();
        assert!(err(&r.base_from_world, &x) < 1e-8, "{:?}", r.base_from_world);
        assert!(err(&r.body_from_tool, &y) < 1e-8, "{:?}", r.body_from_tool);
        assert!(r.rms_position_m < 1e-9 && r.rms_rotation_rad < 1e-9);
        assert!(r.condition.is_finite());
    }

    #[test]
    fn too_few_or_unturned_poses_are_refused() {
        let x = Pose::identity();
        let p = poses(&x, &x);
        assert!(matches!(
            register(&p[..2]),
            Err(RegistrationError::TooFewPoses { got: 2, .. })
        ));
        // Translations only: the rotation about the tool is undetermined.
        let same: Vec<HeldPose> = (0..4)
            .map(|i| {
                let a = pose_from_xyz_rpy([0.4 + 0.05 * i as f64, 0.0, 1.0], [0.0; 3]);
                HeldPose {
                    base_from_tool: a,
                    world_from_body: a,
                }
            })
            .collect();
        assert!(matches!(register(&same), Err(RegistrationError::Degenerate { .. })));
    }
}
