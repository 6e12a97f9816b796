//! How a trial ended, as values: the outcome, why it stopped early, what
//! the robot said, and the record of every sample the control thread kept.

use ilc_core::kinematics::Pose;

use super::stop::StopRequest;
use crate::mocap::AlignedPoses;
use crate::robot::LinkError;

/// Why a trial stopped before its end, as a value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StopCause {
    /// The operator's stop, the e-stop or a shutdown.
    #[error("{0}")]
    Requested(StopRequest),
    /// The live recording failed: the trial stops rather than run unrecorded.
    #[error("recording failed: {0}")]
    Recording(String),
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("the robot reports a fault")]
    RobotFault,
    #[error("the robot kept holding instead of tracking the command")]
    RobotHolding,
    #[error("motion capture failed: {0}")]
    Mocap(String),
    #[error(
        "start refused: joint {joint} measured {measured:.4}, held at {held:.4} (tolerance {tolerance:.4}); the robot moved while held"
    )]
    StartMismatch {
        joint: usize,
        measured: f64,
        held: f64,
        tolerance: f64,
    },
    #[error(
        "start refused: motion capture puts the tool {distance_m:.3} m and {angle_deg:.1}° from where the measured joints put it (tolerance {tolerance_m} m, {tolerance_deg:.0}°); likely cause: {cause}"
    )]
    ToolMismatch {
        distance_m: f64,
        angle_deg: f64,
        tolerance_m: f64,
        tolerance_deg: f64,
        cause: LikelyCause,
    },
    #[error("empty command")]
    EmptyCommand,
    /// Nothing is known of where the robot holds (it has not answered yet):
    /// the start-state check cannot be made, so nothing moves.
    #[error("start refused: where the robot holds is unknown (it has sent no state yet)")]
    HeldUnknown,
    /// A reason recorded earlier, read back for replay.
    #[error("{0}")]
    Recorded(String),
}

/// What most likely makes motion capture disagree with the joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LikelyCause {
    /// The tool is a factor of ~1000 (or more than 10 m) away: millimetres
    /// streamed as metres, or the reverse.
    Units,
    /// Far off or turned: `base_from_world` or the up axis is wrong.
    Registration,
    /// A few tens of centimetres: another rigid body, or `body_from_tool`.
    RigidBody,
}

impl std::fmt::Display for LikelyCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            LikelyCause::Units => {
                "units (motion capture streams millimetres where metres are expected, or the reverse)"
            }
            LikelyCause::Registration => "registration (`base_from_world` or the mocap world's up axis)",
            LikelyCause::RigidBody => "the wrong rigid body, or `body_from_tool`",
        })
    }
}

impl LikelyCause {
    pub(super) fn of(measured: &Pose, expected: &Pose, distance_m: f64, angle_rad: f64) -> LikelyCause {
        let (m, e) = (measured.translation.vector.norm(), expected.translation.vector.norm());
        let ratio = if m > e { m / e.max(1e-9) } else { e / m.max(1e-9) };
        if ratio > 50.0 || distance_m > 10.0 {
            LikelyCause::Units
        } else if distance_m > 1.0 || angle_rad > 45f64.to_radians() {
            LikelyCause::Registration
        } else {
            LikelyCause::RigidBody
        }
    }
}

/// A fault: the trial ends as `failed` (not merely aborted).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Fault {
    #[error("non-finite {what} at sample {sample}")]
    NonFinite { what: &'static str, sample: usize },
    #[error("the trial thread panicked: {0}")]
    Panic(String),
    /// A reason recorded earlier, read back for replay.
    #[error("{0}")]
    Recorded(String),
}

#[derive(Debug, Clone, PartialEq)]
pub enum TrialOutcome {
    Completed,
    /// Stopped early; `samples` of the trial had been executed.
    Aborted {
        cause: StopCause,
        samples: usize,
    },
    /// Ended by a fault.
    Failed {
        fault: Fault,
        samples: usize,
    },
}

impl TrialOutcome {
    /// Why it ended early, as text for records; `None` when completed.
    pub fn reason(&self) -> Option<String> {
        match self {
            TrialOutcome::Completed => None,
            TrialOutcome::Aborted { cause, .. } => Some(cause.to_string()),
            TrialOutcome::Failed { fault, .. } => Some(fault.to_string()),
        }
    }
}

/// Everything measured during one trial, on the command timeline.
#[derive(Debug, Clone)]
pub struct TrialRecord {
    /// Measurement time of each executed sample (s, link clock).
    pub times_s: Vec<f64>,
    pub commanded: Vec<Vec<f64>>,
    pub measured_joints: Vec<Vec<f64>>,
    /// Tool poses aligned to `times_s`; `None` if mocap delivered nothing valid.
    pub poses: Option<AlignedPoses>,
    pub mocap_frames: usize,
    pub invalid_mocap_frames: usize,
    /// Frames marked invalid because their pose jumped beyond the joints' speeds.
    pub rejected_mocap_jumps: usize,
    /// Wall-clock start of the trial's first command period (ns since the
    /// Unix epoch); 0 if it never started.
    pub started_unix_ns: u64,
    pub outcome: TrialOutcome,
}

impl TrialRecord {
    pub fn completed(&self) -> bool {
        self.outcome == TrialOutcome::Completed
    }
    pub fn empty(capacity: usize) -> TrialRecord {
        TrialRecord {
            times_s: Vec::with_capacity(capacity),
            commanded: Vec::with_capacity(capacity),
            measured_joints: Vec::with_capacity(capacity),
            poses: None,
            mocap_frames: 0,
            invalid_mocap_frames: 0,
            rejected_mocap_jumps: 0,
            started_unix_ns: 0,
            outcome: TrialOutcome::Completed,
        }
    }
    /// A record for a trial that never produced data (a panic before the first sample).
    pub fn failed(fault: Fault) -> TrialRecord {
        let mut r = TrialRecord::empty(0);
        r.outcome = TrialOutcome::Failed { fault, samples: 0 };
        r
    }
}
