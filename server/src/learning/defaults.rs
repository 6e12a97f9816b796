//! A learning session's defaults, in one place: the `learn` and `sweep`
//! commands, the console's sessions and sweeps, and
//! `LearnerSettings::default()` all read these.

use ilc_core::ilc::{FloorTarget, LawKind, StopRule};

/// The paper's law (its gain is the law's own, `LawKind::default_gain`).
pub const LAW: LawKind = LawKind::Paper;
/// Trials without a new best e_norm before a session stops. The paper stops
/// at the first trial that does not improve; three forgive two noisy ones.
pub const PATIENCE: usize = 3;
/// The largest patience and trial budget a session accepts.
pub const MAX_SESSION_TRIALS: usize = 1000;
/// The trial budget, trial 1 included.
pub const MAX_TRIALS: usize = 30;
/// A sweep runs sessions by the hundred: a smaller budget each.
pub const SWEEP_MAX_TRIALS: usize = 20;
/// Trials with a larger fraction of mocap gaps are not learned from.
pub const MAX_GAP_FRACTION: f64 = 0.05;
/// The e_norm that counts as reached when none is named (and no floor is).
pub const TARGET_E_NORM: f64 = 1e-4;

/// The stop rule of a session with these bounds.
pub fn stop_rule(patience: usize, max_trials: usize, floor: Option<FloorTarget>) -> StopRule {
    StopRule {
        patience,
        max_trials,
        min_relative_improvement: 0.0,
        floor,
    }
}
