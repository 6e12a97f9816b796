//! A session as stored on disk: its initial settings, every change made
//! during it, and every executed trial. The learner's state is not stored;
//! it is rebuilt by replaying the recorded trials, which is exact.

use serde::{Deserialize, Serialize};

use super::notes::Note;
use super::settings::{SettingChange, SettingsSpec};
use crate::learning::PlanId;

/// Which reference trajectory a session learns.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TaskSpec {
    /// `lemniscate` or `glass` from the robot config.
    Builtin { name: String },
    /// Timed poses `[t, x, y, z, qx, qy, qz, qw]` uploaded by the operator.
    Custom { name: String, points: Vec<[f64; 8]> },
}

impl TaskSpec {
    pub fn name(&self) -> &str {
        match self {
            TaskSpec::Builtin { name } | TaskSpec::Custom { name, .. } => name,
        }
    }
}

/// One settings change between trials: `{before_trial, by, at_unix_s,
/// change: {field, value}}`. Manifests stored before the change was nested
/// (its `field` and `value` beside the others) still read.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
#[serde(from = "StoredChange")]
pub struct Change {
    /// The change applies from this trial on.
    pub before_trial: usize,
    pub by: String,
    pub at_unix_s: f64,
    pub change: SettingChange,
}

/// Both stored forms of a [`Change`].
#[derive(Deserialize)]
#[serde(untagged)]
enum StoredChange {
    Nested {
        before_trial: usize,
        by: String,
        at_unix_s: f64,
        change: SettingChange,
    },
    Flat {
        before_trial: usize,
        by: String,
        at_unix_s: f64,
        #[serde(flatten)]
        change: SettingChange,
    },
}

impl From<StoredChange> for Change {
    fn from(s: StoredChange) -> Change {
        match s {
            StoredChange::Nested {
                before_trial,
                by,
                at_unix_s,
                change,
            }
            | StoredChange::Flat {
                before_trial,
                by,
                at_unix_s,
                change,
            } => Change {
                before_trial,
                by,
                at_unix_s,
                change,
            },
        }
    }
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Completed,
    /// Stopped early by the operator, the e-stop, the link or the robot.
    Aborted,
    /// Ended by a fault: a panic, a non-finite measurement, a failed recording.
    Failed,
    /// The console stopped (crash, kill) while it ran; recovered on restart.
    Interrupted,
}

impl Outcome {
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Aborted => "aborted",
            Outcome::Failed => "failed",
            Outcome::Interrupted => "interrupted",
        }
    }
}

/// An approved trial whose end is not yet recorded. Written before the
/// first command leaves the console; still present after a restart, it
/// means the console died during the trial.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct InFlight {
    pub trial: usize,
    pub plan_id: PlanId,
    pub approved_by: String,
    pub approved_at_unix_s: f64,
    pub learn_despite_gaps: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct TrialMeta {
    pub trial: usize,
    pub approved_by: String,
    pub approved_at_unix_s: f64,
    /// The hash of the exact joint command that was approved.
    #[serde(default)]
    pub plan_id: Option<PlanId>,
    pub outcome: Outcome,
    pub abort_reason: Option<String>,
    pub learned_from: bool,
    /// The operator chose to learn despite mocap gaps.
    #[serde(alias = "forced")]
    pub learn_despite_gaps: bool,
    pub e_norm: Option<f64>,
    pub max_position_error_m: Option<f64>,
    pub max_orientation_error_rad: Option<f64>,
    pub ik_seconds: f64,
    pub ik_failures: usize,
    pub mocap_gap_fraction: f64,
    pub samples: usize,
    /// The recording could not be closed (the trial's data file still holds it all).
    #[serde(default)]
    pub recording_error: Option<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub id: crate::ids::SessionId,
    pub created_unix_s: f64,
    pub created_by: String,
    pub robot: String,
    /// The calibrated model its IK uses (`None`: the robot config's own).
    #[serde(default)]
    pub model: Option<u32>,
    pub task: TaskSpec,
    pub initial: SettingsSpec,
    pub current: SettingsSpec,
    pub changes: Vec<Change>,
    pub trials: Vec<TrialMeta>,
    /// Rejected plans, for the session report.
    pub rejected: Vec<Rejection>,
    #[serde(default)]
    pub in_flight: Option<InFlight>,
    /// Operator notes, oldest first.
    #[serde(default)]
    pub notes: Vec<Note>,
}

impl crate::journal::StoredManifest for Manifest {
    fn id(&self) -> crate::ids::SessionId {
        self.id
    }
    fn label(&self) -> String {
        self.task.name().to_string()
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct Rejection {
    pub trial: usize,
    #[serde(default)]
    pub plan_id: Option<PlanId>,
    pub by: String,
    pub at_unix_s: f64,
    pub reason: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_change_stored_flat_before_it_was_nested_still_reads() {
        let flat = r#"{"before_trial": 3, "by": "alice", "at_unix_s": 1.5, "field": "patience", "value": 4}"#;
        let c: Change = serde_json::from_str(flat).unwrap();
        assert_eq!(c.change, SettingChange::Patience(4));
        let written = serde_json::to_value(&c).unwrap();
        assert_eq!(written["change"]["field"], "patience");
        assert!(written.get("field").is_none());
        assert_eq!(serde_json::from_value::<Change>(written).unwrap(), c);
    }
}
