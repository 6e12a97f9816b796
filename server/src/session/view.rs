//! What the API shows of a session: its stored record, and what the live
//! session adds (phase, learner, pending and executing plans).

use serde::Serialize;

use super::manifest::{Change, Manifest, Rejection, TrialMeta};
use super::notes::Note;
use super::phase::SessionState;
use super::settings::SettingsSpec;
use crate::learning::PlanId;

/// A session that could not be restored, and why.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct RestoreFailure {
    #[schema(value_type = u64)]
    pub session: crate::ids::SessionId,
    pub reason: String,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct SessionView {
    #[schema(value_type = u64)]
    pub id: crate::ids::SessionId,
    pub state: SessionState,
    pub task: String,
    pub robot: String,
    pub created_unix_s: f64,
    pub created_by: String,
    pub settings: SettingsSpec,
    pub changes: Vec<Change>,
    /// Operator notes, oldest first.
    pub notes: Vec<Note>,
    pub trials: Vec<TrialMeta>,
    pub rejected: Vec<Rejection>,
    pub best_trial: Option<usize>,
    pub best_e_norm: Option<f64>,
    pub stopped_because: Option<String>,
    pub next_trial: usize,
    pub samples: usize,
    pub sample_period_s: f64,
    /// The plan awaiting approval, if any.
    pub pending_plan_id: Option<PlanId>,
    /// The trial on the robot and its plan id, if one runs.
    pub executing: Option<ExecutingTrial>,
    /// Why this stored session is only shown, never run: it breaks a bound
    /// of this console's configuration (a task longer than
    /// `max_task_duration_s`, say). `None` for a session that can run.
    pub read_only: Option<String>,
}

pub type TrialView = TrialMeta;

/// The trial on the robot and the plan it runs.
#[derive(Debug, Clone, Serialize, PartialEq, utoipa::ToSchema)]
pub struct ExecutingTrial {
    pub trial: usize,
    pub plan_id: PlanId,
}

impl SessionView {
    /// The view of a manifest alone: nothing learned, nothing pending.
    pub fn stored(m: &Manifest, state: SessionState) -> SessionView {
        SessionView {
            id: m.id,
            state,
            task: m.task.name().into(),
            robot: m.robot.clone(),
            created_unix_s: m.created_unix_s,
            created_by: m.created_by.clone(),
            settings: m.current.clone(),
            changes: m.changes.clone(),
            notes: m.notes.clone(),
            trials: m.trials.clone(),
            rejected: m.rejected.clone(),
            best_trial: None,
            best_e_norm: None,
            stopped_because: None,
            next_trial: m.trials.len() + 1,
            samples: 0,
            sample_period_s: 0.0,
            pending_plan_id: None,
            executing: None,
            read_only: None,
        }
    }
}
