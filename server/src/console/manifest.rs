//! A session as stored on disk: its initial settings, every change made
//! during it, and every executed trial. The learner's state is not stored;
//! it is rebuilt by replaying the recorded trials, which is exact.

use serde::{Deserialize, Serialize};

use super::settings::{LawName, SettingChange};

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

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct SettingsSpec {
    pub law: LawName,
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
    /// Stop at the measured repeatability floor.
    #[serde(default)]
    pub floor: Option<FloorSpec>,
    /// Repeat the command unchanged (learn nothing) to measure the floor.
    #[serde(default)]
    pub repeat: bool,
}

/// The repeatability floor a session stops at: e_norm × factor.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FloorSpec {
    /// The measured floor (e_norm of the non-repeatable error), in (0, 1).
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    pub e_norm: f64,
    /// Stop at `factor · e_norm`, 1 to 100; 1.5 by default.
    #[serde(default = "default_floor_factor")]
    #[schema(minimum = 1.0, maximum = 100.0)]
    pub factor: f64,
}

fn default_floor_factor() -> f64 {
    ilc_core::ilc::FloorTarget::DEFAULT_FACTOR
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct AutoApprove {
    /// Largest allowed change of any joint from the previous command (rad).
    #[schema(exclusive_minimum = 0.0)]
    pub max_change_rad: f64,
    /// Largest allowed joint speed in the command (rad/s).
    #[schema(exclusive_minimum = 0.0)]
    pub max_speed_rad_s: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct Change {
    /// The change applies from this trial on.
    pub before_trial: usize,
    pub by: String,
    pub at_unix_s: f64,
    #[serde(flatten)]
    pub change: SettingChange,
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
    pub plan_id: String,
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
    pub plan_id: Option<String>,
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
    pub id: u64,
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
    pub notes: Vec<super::notes::Note>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct Rejection {
    pub trial: usize,
    #[serde(default)]
    pub plan_id: Option<String>,
    pub by: String,
    pub at_unix_s: f64,
    pub reason: Option<String>,
}
