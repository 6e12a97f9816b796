//! A session as stored on disk: its initial settings, every change made
//! during it, and every executed trial. The learner's state is not stored;
//! it is rebuilt by replaying the recorded trials, which is exact.

use serde::{Deserialize, Serialize};

/// Which reference trajectory a session learns.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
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

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SettingsSpec {
    pub law: String,
    pub gamma: [f64; 6],
    pub filter_enabled: bool,
    pub filter_order: usize,
    pub filter_cutoff_hz: f64,
    pub filter_padlen: usize,
    pub patience: usize,
    pub max_trials: usize,
    pub max_gap_fraction: f64,
    /// Approve automatically when the preview stays within these bounds.
    pub auto_approve: Option<AutoApprove>,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct AutoApprove {
    /// Largest allowed change of any joint from the previous command (rad).
    pub max_change_rad: f64,
    /// Largest allowed joint speed in the command (rad/s).
    pub max_speed_rad_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Change {
    /// The change applies from this trial on.
    pub before_trial: usize,
    pub by: String,
    pub at_unix_s: f64,
    pub field: String,
    pub value: serde_json::Value,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TrialMeta {
    pub trial: usize,
    pub approved_by: String,
    pub approved_at_unix_s: f64,
    /// `completed` or `aborted`.
    pub outcome: String,
    pub abort_reason: Option<String>,
    pub learned_from: bool,
    /// The operator chose to learn despite mocap gaps.
    pub forced: bool,
    pub e_norm: Option<f64>,
    pub max_position_error_m: Option<f64>,
    pub max_orientation_error_rad: Option<f64>,
    pub ik_seconds: f64,
    pub ik_failures: usize,
    pub mocap_gap_fraction: f64,
    pub samples: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    pub id: u64,
    pub created_unix_s: f64,
    pub created_by: String,
    pub robot: String,
    pub task: TaskSpec,
    pub initial: SettingsSpec,
    pub current: SettingsSpec,
    pub changes: Vec<Change>,
    pub trials: Vec<TrialMeta>,
    /// Rejected plans, for the session report.
    pub rejected: Vec<Rejection>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Rejection {
    pub trial: usize,
    pub by: String,
    pub at_unix_s: f64,
    pub reason: Option<String>,
}
