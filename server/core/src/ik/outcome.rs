//! What the IK returns per sample.

use nalgebra::Vector6;

/// How one sample ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IkStatus {
    /// Every pose component is within ε and the joint limits hold.
    Solved,
    /// The solver stopped without meeting ε for a reason other than
    /// infeasibility (a QP that did not converge numerically).
    ToleranceNotMet,
    /// No configuration within the joint (and velocity) limits reaches the
    /// target: the returned joints are the closest the limits allow.
    Infeasible,
    /// The SQP iteration budget ran out before ε was met.
    IterationLimit,
}

impl IkStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            IkStatus::Solved => "solved",
            IkStatus::ToleranceNotMet => "tolerance_not_met",
            IkStatus::Infeasible => "infeasible",
            IkStatus::IterationLimit => "iteration_limit",
        }
    }
    pub fn is_solved(self) -> bool {
        self == IkStatus::Solved
    }
}

/// A constraint that holds with equality at the returned configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActiveConstraint {
    LowerLimit {
        joint: usize,
    },
    UpperLimit {
        joint: usize,
    },
    /// `θ(j) − θ(j−1) = ±v_max·Δt`.
    Velocity {
        joint: usize,
    },
}

/// One solved (or not) sample.
#[derive(Debug, Clone)]
pub struct IkSample {
    /// Controlled joint positions, config order. Always within the limits.
    pub joints: Vec<f64>,
    pub status: IkStatus,
    /// `X_des − f(θ)` at the returned joints (the product's pose error).
    pub residual: Vector6<f64>,
    /// SQP iterations (one QP each).
    pub iterations: u32,
    /// How many of those QPs Clarabel solved (the rest passed the hot start).
    pub clarabel_solves: u32,
    pub active: Vec<ActiveConstraint>,
}

impl IkSample {
    /// Euclidean norm of the position residual (m).
    pub fn position_error_m(&self) -> f64 {
        self.residual.fixed_rows::<3>(0).norm()
    }
    /// Angle of the orientation residual (rad).
    pub fn orientation_error_rad(&self) -> f64 {
        self.residual.fixed_rows::<3>(3).norm()
    }
}

/// A whole trajectory's outcome, samples in order.
#[derive(Debug, Clone)]
pub struct IkTrajectory {
    pub samples: Vec<IkSample>,
}

impl IkTrajectory {
    /// Indices of samples that are not [`IkStatus::Solved`].
    pub fn failures(&self) -> Vec<usize> {
        self.samples
            .iter()
            .enumerate()
            .filter(|(_, s)| !s.status.is_solved())
            .map(|(i, _)| i)
            .collect()
    }
    pub fn all_solved(&self) -> bool {
        self.samples.iter().all(|s| s.status.is_solved())
    }
    /// Largest element-wise residual over all samples.
    pub fn max_residual(&self) -> f64 {
        self.samples.iter().map(|s| s.residual.amax()).fold(0.0, f64::max)
    }
    /// Joint positions as rows.
    pub fn joints(&self) -> Vec<Vec<f64>> {
        self.samples.iter().map(|s| s.joints.clone()).collect()
    }
}
