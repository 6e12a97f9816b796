//! Sessions side by side: the convergence of each (the `paper` law against
//! `secant`, say), trials to a target and final errors.

use serde::Serialize;

use super::settings::SettingsSpec;
use super::view::SessionView;

/// Sessions one comparison takes: enough for a law × gain study, few enough
/// that the overlay stays readable.
pub const MAX_COMPARED: usize = 8;
/// The e_norm that counts as reached when the request names none: the
/// offline sweep's default.
pub const DEFAULT_TARGET_E_NORM: f64 = crate::learning::defaults::TARGET_E_NORM;

/// What `GET /api/compare` reports.
#[derive(Debug, Clone, Serialize, PartialEq, utoipa::ToSchema)]
pub struct Comparison {
    /// e_norm that counts as reached.
    pub target_e_norm: f64,
    pub sessions: Vec<ComparedSession>,
}

/// One session of a comparison.
#[derive(Debug, Clone, Serialize, PartialEq, utoipa::ToSchema)]
pub struct ComparedSession {
    #[schema(value_type = u64)]
    pub id: crate::ids::SessionId,
    pub task: String,
    pub created_unix_s: f64,
    /// Settings at the end of the session (after every change).
    pub settings: SettingsSpec,
    /// Changes made between trials.
    pub changes: usize,
    /// Every evaluated trial's e_norm, in order.
    pub convergence: Vec<ConvergencePoint>,
    /// First trial at or below the target; `None` if never.
    pub trials_to_target: Option<usize>,
    pub trials: usize,
    pub best_trial: Option<usize>,
    pub best_e_norm: Option<f64>,
    /// The last evaluated trial's metrics.
    pub final_e_norm: Option<f64>,
    pub final_max_position_error_m: Option<f64>,
    pub final_max_orientation_error_rad: Option<f64>,
    pub stopped_because: Option<String>,
}

/// One evaluated trial of a compared session.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, utoipa::ToSchema)]
pub struct ConvergencePoint {
    pub trial: usize,
    pub e_norm: f64,
}

impl Comparison {
    /// `views` (2 to [`MAX_COMPARED`] distinct sessions; checked by the caller) side by side.
    pub fn of(views: Vec<SessionView>, target_e_norm: f64) -> Comparison {
        let mut sessions = Vec::with_capacity(views.len());
        for v in views {
            let id = v.id;
            let evaluated: Vec<_> = v.trials.iter().filter(|t| t.e_norm.is_some()).collect();
            let convergence: Vec<ConvergencePoint> = evaluated
                .iter()
                .filter_map(|t| t.e_norm.map(|e_norm| ConvergencePoint { trial: t.trial, e_norm }))
                .collect();
            let last = evaluated.last();
            sessions.push(ComparedSession {
                id,
                task: v.task,
                created_unix_s: v.created_unix_s,
                settings: v.settings,
                changes: v.changes.len(),
                trials_to_target: convergence.iter().find(|c| c.e_norm <= target_e_norm).map(|c| c.trial),
                convergence,
                trials: v.trials.len(),
                best_trial: v.best_trial,
                best_e_norm: v.best_e_norm,
                final_e_norm: last.and_then(|t| t.e_norm),
                final_max_position_error_m: last.and_then(|t| t.max_position_error_m),
                final_max_orientation_error_rad: last.and_then(|t| t.max_orientation_error_rad),
                stopped_because: v.stopped_because,
            });
        }
        Comparison {
            target_e_norm,
            sessions,
        }
    }
}
