//! What the IK returns per sample.

use nalgebra::Vector6;

/// How one sample ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IkStatus {
    /// Every pose component is within ε and the joint limits hold.
    Solved,
    /// No attempt met ε, but nothing shows the target is out of reach: the
    /// joints are the best found and the residual says by how much they miss.
    NotConverged,
    /// The target is out of reach: beyond the chain's maximum reach, or
    /// every attempt ended farther than
    /// [`RestartSettings::infeasible_residual_m`](super::RestartSettings)
    /// from it. The joints are the closest found.
    Infeasible,
}

impl IkStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            IkStatus::Solved => "solved",
            IkStatus::NotConverged => "not_converged",
            IkStatus::Infeasible => "infeasible",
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
    /// Seeds tried after the first (0: the first attempt succeeded).
    pub restarts: u32,
    /// Set when this sample moves a joint faster than its velocity limit
    /// from the previous one (a restart's jump), so continuity is never
    /// broken silently.
    pub velocity_excess: Option<VelocityExcess>,
    pub active: Vec<ActiveConstraint>,
}

/// The joint that moves fastest beyond its limit between two samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityExcess {
    pub joint: usize,
    /// |Δθ|/Δt (rad/s or m/s).
    pub rate: f64,
    pub limit: f64,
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
    /// Indices of samples that jump faster than the velocity limits allow.
    pub fn jumps(&self) -> Vec<usize> {
        self.samples
            .iter()
            .enumerate()
            .filter(|(_, s)| s.velocity_excess.is_some())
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
