//! The SQP driver: single targets and whole trajectories.

use nalgebra::{Matrix6xX, Vector6};

use std::time::Instant;

use super::newton::newton;
use super::outcome::{ActiveConstraint, IkSample, IkStatus, IkTrajectory, VelocityExcess};
use super::qp::{QpPath, TaskQp};
use crate::kinematics::{Pose, RobotModel, pose_error};
use crate::random::Rng;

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
    /// Restarts for targets the warm start cannot reach.
    pub restart: RestartSettings,
}

/// The global mode for cold solves, after TRAC-IK: when a target is far
/// from where the solver starts, a local method stops in a local minimum of
/// the elastic problem and would call a reachable pose unreachable. So a
/// cold solve tries seeds in a fixed order (the start, the reference pose,
/// then seeded random configurations inside the limits), each with a fast
/// joint-limited Newton pass, and the SQP polishes the first that meets ε
/// towards the eq. (1) optimum.
#[derive(Debug, Clone, PartialEq)]
pub struct RestartSettings {
    /// Random configurations tried after the start and the reference pose.
    /// 0 leaves only those two.
    pub restarts: u32,
    /// Wall-clock budget for one sample's attempts (s). `None` bounds them by
    /// count only, which keeps results independent of machine speed; a
    /// budget that binds makes them depend on it.
    pub time_budget_s: Option<f64>,
    /// Seed of the random configurations: the same input and seed give the
    /// same output.
    pub seed: u64,
    /// A trajectory target farther than this from its predecessor (m) is
    /// solved cold, without velocity limits, and any jump is reported: a
    /// path with a gap should not be crawled towards at v_max.
    pub cold_jump_m: f64,
    /// Newton iterations per seed. Converging seeds need 5–15; more only
    /// spends time on seeds that are stuck.
    pub newton_iterations: u32,
    /// SQP iterations spent polishing a Newton solution towards the eq. (1)
    /// optimum; the least-cost iterate within ε is kept.
    pub polish_iterations: u32,
    /// When nothing met ε, a position residual above this (m) is reported
    /// `infeasible`, smaller ones `not_converged`: restarts from many seeds
    /// that all end this far away mean the limits keep the tool away.
    pub infeasible_residual_m: f64,
    /// What a cold solve returns once a seed meets ε.
    pub cold: ColdSolve,
}

/// What a cold solve returns once a seed's Newton pass meets ε.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColdSolve {
    /// That seed's pose, as is: within ε of the target and inside the
    /// limits, but not the eq. (1) optimum (TRAC-IK's speed mode).
    Feasible,
    /// Polished by the SQP towards the eq. (1) optimum (the default: what
    /// the learner's trajectories start from).
    #[default]
    Optimal,
}

impl Default for RestartSettings {
    fn default() -> Self {
        RestartSettings {
            restarts: 64,
            time_budget_s: None,
            seed: 0x11c,
            cold_jump_m: 0.05,
            newton_iterations: 30,
            polish_iterations: 10,
            infeasible_residual_m: 0.01,
            cold: ColdSolve::Optimal,
        }
    }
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
            restart: RestartSettings::default(),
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
    #[error("restart time budget must be finite and > 0, got {0}")]
    BadTimeBudget(f64),
    #[error("cold jump threshold must be finite and > 0, got {0}")]
    BadColdJump(f64),
    #[error("infeasible residual must be finite and > 0, got {0}")]
    BadInfeasibleResidual(f64),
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
        if let Some(b) = settings.restart.time_budget_s
            && !positive(b)
        {
            return Err(IkError::BadTimeBudget(b));
        }
        if !positive(settings.restart.cold_jump_m) {
            return Err(IkError::BadColdJump(settings.restart.cold_jump_m));
        }
        if !positive(settings.restart.infeasible_residual_m) {
            return Err(IkError::BadInfeasibleResidual(settings.restart.infeasible_residual_m));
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

    /// Solves one target cold from `start` (clamped into the limits): a
    /// Newton pass first, then deterministic restarts (see
    /// [`RestartSettings`]), each success polished by the SQP.
    pub fn solve(&mut self, target: &Pose, start: &[f64]) -> Result<IkSample, IkError> {
        self.check_start(start)?;
        check_target(target, 0)?;
        let (lower, upper) = self.joint_box();
        let seed = self.settings.restart.seed;
        Ok(self.solve_cold(target, start, &lower, &upper, seed))
    }

    /// Solves the targets in order, each warm-started from the previous
    /// solution and the first from the reference pose; with velocity limits
    /// set, consecutive solutions also satisfy them.
    pub fn solve_trajectory(&mut self, targets: &[Pose]) -> Result<IkTrajectory, IkError> {
        let start = self.model.reference().to_vec();
        self.solve_trajectory_from(targets, &start)
    }

    /// As [`Ik::solve_trajectory`], warm-starting the first sample from `start`.
    ///
    /// The first sample is solved cold. Every later one is warm-started
    /// from its predecessor (inside the velocity box when velocity limits
    /// are set); only where that fails, or where the target jumped farther
    /// than [`RestartSettings::cold_jump_m`], are restarts taken. A restart
    /// that leaves a joint faster than its velocity limit says so in
    /// [`IkSample::velocity_excess`].
    pub fn solve_trajectory_from(&mut self, targets: &[Pose], start: &[f64]) -> Result<IkTrajectory, IkError> {
        self.check_start(start)?;
        for (i, t) in targets.iter().enumerate() {
            check_target(t, i)?;
        }
        let limits = self.reported_velocity_limits();
        let (joint_lower, joint_upper) = self.joint_box();
        let mut samples: Vec<IkSample> = Vec::with_capacity(targets.len());
        for (i, target) in targets.iter().enumerate() {
            // Each sample's restarts draw from their own stream, so a sample's
            // outcome does not depend on how many restarts came before it.
            let seed = self.settings.restart.seed ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            let mut sample = match samples.last() {
                None => self.solve_cold(target, start, &joint_lower, &joint_upper, seed),
                Some(prev) => {
                    let prev = prev.joints.clone();
                    let jump = (target.translation.vector - targets[i - 1].translation.vector).norm();
                    if jump > self.settings.restart.cold_jump_m {
                        self.solve_cold(target, &prev, &joint_lower, &joint_upper, seed)
                    } else {
                        let (lower, upper) = self.velocity_box(&prev);
                        let warm = self.sqp(target, &prev, &lower, &upper);
                        if warm.status.is_solved() {
                            warm
                        } else {
                            let cold = self.solve_cold(target, &prev, &lower, &upper, seed);
                            if cold.status.is_solved() || cold.residual.norm() < warm.residual.norm() {
                                cold
                            } else {
                                warm
                            }
                        }
                    }
                }
            };
            if let (Some(prev), Some(limits)) = (samples.last(), &limits) {
                sample.velocity_excess =
                    velocity_excess(&prev.joints, &sample.joints, limits, self.settings.sample_period_s);
            }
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

    fn joint_box(&self) -> (Vec<f64>, Vec<f64>) {
        self.model.joints().iter().map(|j| (j.lower, j.upper)).unzip()
    }

    /// The joint box intersected with `previous ± v_max·Δt` when velocity
    /// limits are set.
    fn velocity_box(&self, previous: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let joints = self.model.joints();
        match &self.settings.velocity_limits {
            Some(v) => (0..joints.len())
                .map(|k| {
                    let d = v[k] * self.settings.sample_period_s;
                    (
                        (previous[k] - d).max(joints[k].lower),
                        (previous[k] + d).min(joints[k].upper),
                    )
                })
                .unzip(),
            None => self.joint_box(),
        }
    }

    /// The limits a jump is reported against: the configured velocity
    /// limits, else the URDF's where every joint has one.
    fn reported_velocity_limits(&self) -> Option<Vec<f64>> {
        self.settings
            .velocity_limits
            .clone()
            .or_else(|| self.model.joints().iter().map(|j| j.velocity_limit).collect())
    }

    /// Newton from the start, the reference and random configurations in
    /// `[lower, upper]`, in that order, until one meets ε; the first that
    /// does is polished by the SQP. Deterministic for a given `seed` unless
    /// [`RestartSettings::time_budget_s`] cuts the attempts short.
    fn solve_cold(&mut self, target: &Pose, start: &[f64], lower: &[f64], upper: &[f64], seed: u64) -> IkSample {
        let started = Instant::now();
        let eps = self.settings.tolerance;
        let restart = self.settings.restart.clone();
        let (centre, radius) = self.model.reach();
        if (target.translation.vector - centre).norm() > radius {
            // Provably out of reach: no attempt can succeed.
            let mut s = self.sqp(target, start, lower, upper);
            s.status = IkStatus::Infeasible;
            return s;
        }
        let mut rng = Rng::new(seed);
        let mut seeds_tried = 0_u32;
        let mut newton_iterations = 0;
        let mut best: Option<(Vec<f64>, f64)> = None;
        let attempts = 2 + restart.restarts;
        for attempt in 0..attempts {
            if attempt > 0
                && let Some(budget) = restart.time_budget_s
                && started.elapsed().as_secs_f64() > budget
            {
                break;
            }
            let seed_joints: Vec<f64> = match attempt {
                0 => start.to_vec(),
                1 => self.model.reference().to_vec(),
                _ => random_in(&mut rng, lower, upper),
            };
            seeds_tried = attempt;
            let end = newton(
                &self.model,
                target,
                &seed_joints,
                lower,
                upper,
                0.5 * eps,
                restart.newton_iterations,
                self.settings.trust_region,
                &mut self.jacobian,
            );
            newton_iterations += end.iterations;
            if end.error.amax() <= eps {
                let polished = match restart.cold {
                    ColdSolve::Optimal => {
                        Some(self.sqp_within(target, &end.joints, lower, upper, restart.polish_iterations))
                            .filter(|p| p.status.is_solved())
                    }
                    ColdSolve::Feasible => None,
                };
                let mut sample =
                    polished.unwrap_or_else(|| self.sample_at(end.joints, end.error, IkStatus::Solved, lower, upper));
                sample.iterations += newton_iterations;
                sample.restarts = attempt;
                return sample;
            }
            let norm = end.error.norm();
            if best.as_ref().is_none_or(|(_, b)| norm < *b) {
                best = Some((end.joints, norm));
            }
        }
        // No seed converged: the SQP from the closest point found decides
        // between a local minimum and a target the limits keep away.
        let from = best.map(|(q, _)| q).unwrap_or_else(|| start.to_vec());
        let mut sample = self.sqp(target, &from, lower, upper);
        sample.iterations += newton_iterations;
        sample.restarts = seeds_tried;
        sample
    }

    /// The SQP of eqs. (1)–(4) from `start`, inside `[lower, upper]`.
    fn sqp(&mut self, target: &Pose, start: &[f64], lower: &[f64], upper: &[f64]) -> IkSample {
        let budget = self.settings.max_iterations;
        self.sqp_within(target, start, lower, upper, budget)
    }

    /// The SQP with an iteration budget. Of the iterates that meet ε the
    /// one of least eq. (1) cost is kept, so a polish that wanders off the
    /// tolerance box while descending never loses a solution it had.
    fn sqp_within(&mut self, target: &Pose, start: &[f64], lower: &[f64], upper: &[f64], budget: u32) -> IkSample {
        let n = self.model.dof();
        let eps = self.settings.tolerance;
        let mut q: Vec<f64> = (0..n).map(|k| start[k].clamp(lower[k], upper[k])).collect();
        let mut error = pose_error(target, &self.model.forward_with_jacobian(&q, &mut self.jacobian));
        let mut iterations = 0;
        let mut clarabel_solves = 0;
        let mut best_norm = f64::INFINITY;
        let mut stalled = 0;
        let mut solved = false;
        let cost = |q: &[f64], model: &RobotModel| -> f64 {
            let (w, r) = (model.weights(), model.reference());
            (0..q.len()).map(|k| w[k] * (q[k] - r[k]).powi(2)).sum()
        };
        let mut best_within: Option<(Vec<f64>, Vector6<f64>, f64)> =
            (error.amax() <= eps).then(|| (q.clone(), error, cost(&q, &self.model)));
        while iterations < budget {
            iterations += 1;
            let r = self.settings.trust_region;
            let reference = self.model.reference();
            let weights = self.model.weights();
            for k in 0..n {
                self.gradient[k] = 2.0 * weights[k] * (q[k] - reference[k]);
                self.lo[k] = (lower[k] - q[k]).max(-r);
                self.hi[k] = (upper[k] - q[k]).min(r);
            }
            let Ok(step) = self
                .qp
                .solve(&self.jacobian, &error, 0.5 * eps, &self.gradient, &self.lo, &self.hi)
            else {
                break;
            };
            clarabel_solves += u32::from(step.path == QpPath::Clarabel);
            let needed_slack = step.max_slack > 0.01 * eps;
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
            error = pose_error(target, &self.model.forward_with_jacobian(&q, &mut self.jacobian));
            let within = error.amax() <= eps;
            if within && step_size <= self.settings.step_tolerance {
                solved = true;
                break;
            }
            if within {
                let c = cost(&q, &self.model);
                if best_within.as_ref().is_none_or(|(_, _, b)| c < *b) {
                    best_within = Some((q.clone(), error, c));
                }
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
        if !solved
            && error.amax() > eps
            && let Some((best_q, best_error, _)) = best_within
        {
            q = best_q;
            error = best_error;
        }
        let status = if error.amax() <= eps {
            IkStatus::Solved
        } else if error.fixed_rows::<3>(0).norm() > self.settings.restart.infeasible_residual_m {
            IkStatus::Infeasible
        } else {
            IkStatus::NotConverged
        };
        let mut sample = self.sample_at(q, error, status, lower, upper);
        sample.iterations = iterations;
        sample.clarabel_solves = clarabel_solves;
        sample
    }

    /// A sample at `q`, with the constraints that hold with equality there.
    fn sample_at(&self, q: Vec<f64>, error: Vector6<f64>, status: IkStatus, lower: &[f64], upper: &[f64]) -> IkSample {
        let joints = self.model.joints();
        let mut active = Vec::new();
        for k in 0..q.len() {
            let j = &joints[k];
            if q[k] <= j.lower + 1e-9 {
                active.push(ActiveConstraint::LowerLimit { joint: k });
            } else if q[k] >= j.upper - 1e-9 {
                active.push(ActiveConstraint::UpperLimit { joint: k });
            } else if q[k] <= lower[k] + 1e-12 || q[k] >= upper[k] - 1e-12 {
                active.push(ActiveConstraint::Velocity { joint: k });
            }
        }
        IkSample {
            joints: q,
            status,
            residual: error,
            iterations: 0,
            clarabel_solves: 0,
            restarts: 0,
            velocity_excess: None,
            active,
        }
    }
}

/// Uniform in the box; an unbounded (continuous) joint draws from one turn.
fn random_in(rng: &mut Rng, lower: &[f64], upper: &[f64]) -> Vec<f64> {
    lower
        .iter()
        .zip(upper)
        .map(|(&lo, &hi)| {
            let lo = if lo.is_finite() { lo } else { -std::f64::consts::PI };
            let hi = if hi.is_finite() { hi } else { std::f64::consts::PI };
            rng.range(lo, hi.max(lo))
        })
        .collect()
}

/// The joint that moved fastest beyond its limit between two samples, if any.
fn velocity_excess(previous: &[f64], next: &[f64], limits: &[f64], period_s: f64) -> Option<VelocityExcess> {
    let mut worst: Option<VelocityExcess> = None;
    for (joint, ((a, b), &limit)) in previous.iter().zip(next).zip(limits).enumerate() {
        let rate = (b - a).abs() / period_s;
        // A hair of slack for the velocity box's own rounding.
        if rate > limit * (1.0 + 1e-9) + 1e-12 && worst.as_ref().is_none_or(|w| rate / limit > w.rate / w.limit) {
            worst = Some(VelocityExcess { joint, rate, limit });
        }
    }
    worst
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
