//! Optimisation-based inverse kinematics (the paper's §III-C, eqs. 1–4).
//!
//! For each target pose `X_des` it finds
//! `argmin Σ wᵢ(θᵢ − θᵢʳᵉᶠ)²  s.t.  |X_des − f(θ)| ≤ ε (element-wise),  θ_min ≤ θ ≤ θ_max`
//! and, in trajectory mode, `|θ(j) − θ(j−1)| ≤ v_max·Δt`. The nonlinear problem
//! is solved by sequential quadratic programming: at each iterate the pose
//! error is linearised with the geometric Jacobian and one QP is solved with
//! Clarabel. The QP is built once and only its data is updated afterwards.
//!
//! Far from the start the local SQP can stall in a local minimum, so cold
//! solves (a single target, a trajectory's first sample, a jump, or a warm
//! start that failed) restart from several seeds: see [`RestartSettings`].
//!
//! Outcomes are values: every sample carries a [`IkStatus`], its residual and
//! the constraints that ended active, so callers see exactly which samples
//! failed and by how much.

mod newton;
mod outcome;
mod qp;
mod solver;

pub use outcome::{ActiveConstraint, IkSample, IkStatus, IkTrajectory, VelocityExcess};
pub use solver::{ColdSolve, Ik, IkError, IkSettings, RestartSettings};
