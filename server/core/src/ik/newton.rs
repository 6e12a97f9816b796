//! A joint-limited Newton (damped least-squares) pass: the fast first attempt
//! of a cold solve.
//!
//! It ignores the eq. (1) cost and only drives the pose error to zero, which
//! is why it converges from far away where the SQP, pulled towards the
//! reference pose by its cost and held back by its trust region, stalls in a
//! local minimum of the elastic problem. The SQP then polishes its result
//! towards the cost's optimum from a point that already meets ε.

use nalgebra::{Matrix6, Matrix6xX, Vector6};

use crate::kinematics::{Pose, RobotModel, pose_error};

/// Damping of the least-squares step, in the units of the pose error: small
/// enough to keep quadratic convergence near a solution, large enough to
/// bound the step near a singularity.
const DAMPING: f64 = 1e-3;
/// Iterations without a 1 % reduction of the error before giving up on a seed.
const STALL_ITERATIONS: u32 = 4;

/// Where a Newton pass ended.
pub(crate) struct NewtonEnd {
    pub joints: Vec<f64>,
    pub error: Vector6<f64>,
    pub iterations: u32,
}

/// Runs at most `iterations` damped Newton steps from `seed` (clamped into
/// `[lower, upper]`), each at most `max_step` per joint, until every pose
/// component is within `tolerance`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn newton(
    model: &RobotModel,
    target: &Pose,
    seed: &[f64],
    lower: &[f64],
    upper: &[f64],
    tolerance: f64,
    iterations: u32,
    max_step: f64,
    jacobian: &mut Matrix6xX<f64>,
) -> NewtonEnd {
    let n = model.dof();
    let mut q: Vec<f64> = (0..n).map(|k| seed[k].clamp(lower[k], upper[k])).collect();
    let mut error = pose_error(target, &model.forward_with_jacobian(&q, jacobian));
    let mut best = error.norm();
    let mut stalled = 0;
    let mut used = 0;
    let mut dq = vec![0.0; n];
    while used < iterations && error.amax() > tolerance {
        used += 1;
        // A joint on a bound whose step would push it further out is frozen
        // for this step (its column removed), so that the others take up
        // the work instead of the clamp silently eating it.
        let mut frozen = vec![false; n];
        for _pass in 0..2 {
            step(jacobian, &error, &frozen, &mut dq);
            let mut changed = false;
            for k in 0..n {
                if !frozen[k] && ((q[k] <= lower[k] && dq[k] < 0.0) || (q[k] >= upper[k] && dq[k] > 0.0)) {
                    frozen[k] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        let largest = dq.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let scale = if largest > max_step { max_step / largest } else { 1.0 };
        for k in 0..n {
            q[k] = (q[k] + scale * dq[k]).clamp(lower[k], upper[k]);
        }
        error = pose_error(target, &model.forward_with_jacobian(&q, jacobian));
        let norm = error.norm();
        if norm < 0.99 * best {
            best = norm;
            stalled = 0;
        } else {
            stalled += 1;
            if stalled >= STALL_ITERATIONS {
                break;
            }
        }
    }
    NewtonEnd {
        joints: q,
        error,
        iterations: used,
    }
}

/// `dq = Jᵀ(JJᵀ + λ²I)⁻¹e` over the joints not frozen.
fn step(jacobian: &Matrix6xX<f64>, error: &Vector6<f64>, frozen: &[bool], dq: &mut [f64]) {
    let mut jjt = Matrix6::<f64>::identity() * (DAMPING * DAMPING);
    for (k, &f) in frozen.iter().enumerate() {
        if !f {
            let c = jacobian.column(k);
            jjt += c * c.transpose();
        }
    }
    // JJᵀ + λ²I is symmetric positive definite, so Cholesky cannot fail for λ > 0.
    let y = match jjt.cholesky() {
        Some(ch) => ch.solve(error),
        None => Vector6::zeros(),
    };
    for (k, d) in dq.iter_mut().enumerate() {
        *d = if frozen[k] { 0.0 } else { jacobian.column(k).dot(&y) };
    }
}
