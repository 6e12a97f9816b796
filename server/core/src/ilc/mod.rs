//! Task-space iterative learning control (the paper's §III-D, eqs. 5–6).
//!
//! The learner owns the desired trajectory `X_des`, takes a finished trial's
//! measured tool poses and returns the next `X_des`; the IK maps it to joints.
//! No I/O and no clock: the headless runner and the server drive the very
//! same code.

mod convergence;
mod dynamics;
mod floor;
mod gain;
mod law;
mod metrics;
mod norm_optimal;
mod stop;

pub use convergence::{AxisFactor, CHECK_FREQUENCIES, Convergence, GROWTH_TOLERANCE, Operator, Verdict, check};
pub use dynamics::{AxisModel, Dynamics, TrialSignals, Unidentified, frequency_grid, identify};
pub use floor::{FloorError, RepeatabilityFloor, repeatability_floor};
pub use gain::{Gain, GainError};
pub use law::{
    HISTORY_TRIALS, LawKind, LearnError, Learner, SECANT_FAST_RATIO, SECANT_MIN_STEP, TrialUpdate, UnknownLaw, compose,
    offset_from,
};
pub use metrics::{TrialMetrics, e_norm, tracking_errors};
pub use norm_optimal::{MAX_LIFTED_SAMPLES, NormOptimalError, step as norm_optimal_step};
pub use stop::{FloorTarget, StopReason, StopRule, StopTracker};
