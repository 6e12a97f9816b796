//! The SQP driver: single targets and whole trajectories.

use nalgebra::{Matrix6xX, Vector6};

use super::outcome::{ActiveConstraint, IkSample, IkStatus, IkTrajectory};
use super::qp::{QpPath, TaskQp};
use crate::kinematics::{Pose, RobotModel, pose_error};

/// Joints closer than this to a bound are put on it (rad or m).
const BOUND_SNAP: f64 = 1e-8;
/// Iterations without progress, while slack is needed, before declaring a target unreachable.
const STALL_ITERATIONS: u32 = 5;

/// Solver settings. Units: metres and radians (pose), seconds (period).
#[derive(Debug, Clone, PartialEq)]
pub struct IkSettings {
    /// ε of eq. (2), applied to each of the six pose-error components.
    ///
    /// The paper used 10⁻³. Because the cost pulls towards the reference pose,
    /// the optimum sits *on* the tolerance box, so ε is a systematic error the
    /// IK adds to every command: at 10⁻³ it alone contributes up to 6·10⁻⁶ to
    /// eq. (5), a third of the paper's final writing error. 10⁻⁵ (10 µm,
    /// 10 µrad) keeps it two orders below motion-capture noise at no extra
    /// cost: the SQP meets the linearised constraints exactly, so the
    /// achieved residual is set by linearisation error, not by ε.
    pub tolerance: f64,
    /// SQP iterations per sample (one QP each).
    pub max_iterations: u32,
    /// A sample is accepted once ε is met and the last step was at most this
    /// (rad or m, ∞-norm): a smaller step would change the joints by less
    /// than the linearisation already does. Trajectory samples at 120 Hz
    /// usually pass after one QP.
    pub step_tolerance: f64,
    /// Largest change of any joint per SQP step, keeping the linearisation honest.
    pub trust_region: f64,
    /// Per-joint |θ(j) − θ(j−1)| / Δt bound for trajectory mode (rad/s or m/s).
    pub velocity_limits: Option<Vec<f64>>,
    /// Δt between trajectory samples (s), used with `velocity_limits`.
    pub sample_period_s: f64,
    /// Cost per unit slack on the task constraints, relative to the largest
    /// joint weight; large enough that slack appears only when no
    /// configuration meets ε.
    pub slack_penalty: f64,
    /// Try the previous active set before calling Clarabel (see `ik::qp`).
    pub hot_start: bool,
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            tolerance: 1e-5,
            max_iterations: 50,
            step_tolerance: 1e-2,
            trust_region: 0.3,
            velocity_limits: None,
            sample_period_s: 1.0 / 120.0,
            slack_penalty: 1e4,
            hot_start: true,
        }
    }
}

/// Invalid settings or inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    #[error("tolerance must be finite and > 0, got {0}")]
    BadTolerance(f64),
    #[error("trust region must be finite and > 0, got {0}")]
    BadTrustRegion(f64),
    #[error("step tolerance must be finite and > 0, got {0}")]
    BadStepTolerance(f64),
    #[error("sample period must be finite and > 0, got {0}")]
    BadSamplePeriod(f64),
    #[error("expected {expected} velocity limits (one per controlled joint), got {got}")]
    VelocityLimitCount { expected: usize, got: usize },
    #[error("velocity limit of joint `{joint}` is {value}; it must be > 0")]
    BadVelocityLimit { joint: String, value: f64 },
    #[error("expected {expected} joint values, got {got}")]
    JointCount { expected: usize, got: usize },
    #[error("target {index} contains a non-finite number")]
    NonFiniteTarget { index: usize },
    #[error("start configuration contains a non-finite number")]
    NonFiniteStart,
}

/// An IK solver for one robot model. It keeps one QP whose data is updated
/// in place from sample to sample.
pub struct Ik {
    model: RobotModel,
    settings: IkSettings,
    qp: TaskQp,
    jacobian: Matrix6xX<f64>,
    gradient: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Ik {
    pub fn new(model: RobotModel, settings: IkSettings) -> Result<Ik, IkError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(settings.tolerance) {
            return Err(IkError::BadTolerance(settings.tolerance));
        }
        if !positive(settings.trust_region) {
            return Err(IkError::BadTrustRegion(settings.trust_region));
        }
        if !positive(settings.step_tolerance) {
            return Err(IkError::BadStepTolerance(settings.step_tolerance));
        }
        if !positive(settings.sample_period_s) {
            return Err(IkError::BadSamplePeriod(settings.sample_period_s));
        }
        if let Some(v) = &settings.velocity_limits {
            if v.len() != model.dof() {
                return Err(IkError::VelocityLimitCount {
                    expected: model.dof(),
                    got: v.len(),
                });
            }
            for (j, &value) in model.joints().iter().zip(v) {
                if value.is_nan() || value <= 0.0 {
                    return Err(IkError::BadVelocityLimit {
                        joint: j.name.clone(),
                        value,
                    });
                }
            }
        }
        let n = model.dof();
        let max_w = model.weights().iter().cloned().fold(0.0, f64::max);
        Ok(Ik {
            qp: TaskQp::new(model.weights(), settings.slack_penalty * max_w, settings.hot_start),
            jacobian: Matrix6xX::zeros(n),
            gradient: vec![0.0; n],
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            model,
            settings,
        })
    }

    pub fn model(&self) -> &RobotModel {
        &self.model
    }
    pub fn settings(&self) -> &IkSettings {
        &self.settings
    }

    /// Solves one target starting from `start` (clamped into the limits).
    pub fn solve(&mut self, target: &Pose, start: &[f64]) -> Result<IkSample, IkError> {
        self.check_start(start)?;
        check_target(target, 0)?;
        Ok(self.solve_sample(target, start, None))
    }

    /// Solves the targets in order, each warm-started from the previous
    /// solution and the first from the reference pose; with velocity limits
    /// set, consecutive solutions also satisfy them.
    pub fn solve_trajectory(&mut self, targets: &[Pose]) -> Result<IkTrajectory, IkError> {
        let start = self.model.reference().to_vec();
        self.solve_trajectory_from(targets, &start)
    }

    /// As [`Ik::solve_trajectory`], warm-starting the first sample from `start`.
    pub fn solve_trajectory_from(&mut self, targets: &[Pose], start: &[f64]) -> Result<IkTrajectory, IkError> {
        self.check_start(start)?;
        for (i, t) in targets.iter().enumerate() {
            check_target(t, i)?;
        }
        let mut samples: Vec<IkSample> = Vec::with_capacity(targets.len());
        for target in targets {
            let sample = match samples.last() {
                None => self.solve_sample(target, start, None),
                Some(prev) => {
                    let prev = prev.joints.clone();
                    self.solve_sample(target, &prev, Some(&prev))
                }
            };
            samples.push(sample);
        }
        Ok(IkTrajectory { samples })
    }

    fn check_start(&self, start: &[f64]) -> Result<(), IkError> {
        if start.len() != self.model.dof() {
            return Err(IkError::JointCount {
                expected: self.model.dof(),
                got: start.len(),
            });
        }
        if start.iter().any(|v| !v.is_finite()) {
            return Err(IkError::NonFiniteStart);
        }
        Ok(())
    }

    fn solve_sample(&mut self, target: &Pose, start: &[f64], previous: Option<&[f64]>) -> IkSample {
        let n = self.model.dof();
        let eps = self.settings.tolerance;
        let joints = self.model.joints();
        let (lower, upper): (Vec<f64>, Vec<f64>) = match (previous, &self.settings.velocity_limits) {
            (Some(prev), Some(v)) => (0..n)
                .map(|k| {
                    let d = v[k] * self.settings.sample_period_s;
                    ((prev[k] - d).max(joints[k].lower), (prev[k] + d).min(joints[k].upper))
                })
                .unzip(),
            _ => joints.iter().map(|j| (j.lower, j.upper)).unzip(),
        };
        let mut q: Vec<f64> = (0..n).map(|k| start[k].clamp(lower[k], upper[k])).collect();
        let mut error = pose_error(target, &self.model.forward_with_jacobian(&q, &mut self.jacobian));
        let mut iterations = 0;
        let mut clarabel_solves = 0;
        let mut needed_slack = false;
        let mut best_norm = f64::INFINITY;
        let mut stalled = 0;
        let mut status = IkStatus::IterationLimit;
        while iterations < self.settings.max_iterations {
            iterations += 1;
            let r = self.settings.trust_region;
            let reference = self.model.reference();
            let weights = self.model.weights();
            for k in 0..n {
                self.gradient[k] = 2.0 * weights[k] * (q[k] - reference[k]);
                self.lo[k] = (lower[k] - q[k]).max(-r);
                self.hi[k] = (upper[k] - q[k]).min(r);
            }
            let step = match self
                .qp
                .solve(&self.jacobian, &error, 0.5 * eps, &self.gradient, &self.lo, &self.hi)
            {
                Ok(step) => {
                    clarabel_solves += u32::from(step.path == QpPath::Clarabel);
                    step
                }
                Err(_) => {
                    status = IkStatus::ToleranceNotMet;
                    break;
                }
            };
            let mut step_size = 0.0_f64;
            for k in 0..n {
                let mut next = (q[k] + step.delta[k]).clamp(lower[k], upper[k]);
                // The interior-point solution stops a hair inside an active
                // bound; put it exactly on the bound.
                if next - lower[k] < BOUND_SNAP {
                    next = lower[k];
                } else if upper[k] - next < BOUND_SNAP {
                    next = upper[k];
                }
                step_size = step_size.max((next - q[k]).abs());
                q[k] = next;
            }
            needed_slack = step.max_slack > 0.01 * eps;
            error = pose_error(target, &self.model.forward_with_jacobian(&q, &mut self.jacobian));
            let within = error.amax() <= eps;
            if within && step_size <= self.settings.step_tolerance {
                status = IkStatus::Solved;
                break;
            }
            if needed_slack {
                // The linearised task could not be met: stop once the
                // residual stops shrinking, the limits keep the tool away.
                let norm = error.norm();
                if norm < best_norm * (1.0 - 1e-6) {
                    best_norm = norm;
                    stalled = 0;
                } else {
                    stalled += 1;
                }
                if stalled >= STALL_ITERATIONS || step_size <= 1e-3 * self.settings.step_tolerance {
                    break;
                }
            } else {
                stalled = 0;
            }
        }
        if status != IkStatus::Solved && status != IkStatus::ToleranceNotMet {
            status = if error.amax() <= eps {
                IkStatus::Solved
            } else if needed_slack {
                IkStatus::Infeasible
            } else {
                IkStatus::IterationLimit
            };
        }
        let mut active = Vec::new();
        for k in 0..n {
            let j = &joints[k];
            if q[k] <= j.lower + 1e-9 {
                active.push(ActiveConstraint::LowerLimit { joint: k });
            } else if q[k] >= j.upper - 1e-9 {
                active.push(ActiveConstraint::UpperLimit { joint: k });
            } else if previous.is_some()
                && self.settings.velocity_limits.is_some()
                && (q[k] <= lower[k] + 1e-12 || q[k] >= upper[k] - 1e-12)
            {
                active.push(ActiveConstraint::Velocity { joint: k });
            }
        }
        IkSample {
            joints: q,
            status,
            residual: Vector6::from(error),
            iterations,
            clarabel_solves,
            active,
        }
    }
}

fn check_target(target: &Pose, index: usize) -> Result<(), IkError> {
    let finite =
        target.translation.vector.iter().all(|v| v.is_finite()) && target.rotation.coords.iter().all(|v| v.is_finite());
    if finite {
        Ok(())
    } else {
        Err(IkError::NonFiniteTarget { index })
    }
}
