//! The JSON bodies of the routes whose answer is not a console type, and
//! the one error shape. Each is a type so that the OpenAPI document is
//! generated from what the handlers really send.

use serde::Serialize;
use utoipa::ToSchema;

use crate::access::Principal;
use crate::control::HardwareStatus;
use crate::recording::TrialData;
use crate::session::RestoreFailure;

/// Every refusal: `{"error": {"code", "message"}}`; the message names the
/// field and the bound.
#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorDetail {
    /// `bad_request`, `unauthorized`, `forbidden`, `not_found`,
    /// `no_control`, `conflict`, `stale_plan`, `estop_latched`,
    /// `robot_busy`, `read_only`, `invalid`, `payload_too_large`,
    /// `unsupported_media_type`, `busy`, `unavailable`, `shutting_down`, …
    pub code: String,
    pub message: String,
}

/// `GET /api/status`.
#[derive(Debug, Serialize, ToSchema)]
pub struct StatusBody {
    pub caller: Principal,
    pub hardware: HardwareStatus,
    pub control_holder: Option<String>,
    pub estop_latched: bool,
    /// From the last e-stop request to the control thread's hold (ms).
    pub estop_to_hold_ms: Option<f64>,
    /// The port of the e-stop's own listener (same host, same routes
    /// `/api/estop` and `/api/estop/reset`, its own thread and runtime).
    pub estop_port: Option<u16>,
    pub trial_running: bool,
    pub sessions: usize,
    pub restore_failures: Vec<RestoreFailure>,
    /// WebSocket subscribers.
    pub viewers: usize,
    /// Audited requests not logged since start: over a caller's rate (20/s,
    /// bursts of 200) or with the journal's queue full.
    pub audit_dropped: u64,
    /// Other journal entries lost to a full queue since start (0 unless the
    /// disk stalls for minutes).
    pub journal_dropped: u64,
    pub version: String,
    /// The listeners' connections (where `serve` runs them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub connections: Option<ConnectionsBody>,
}

/// The open-file limit and each listener's connections since start.
#[derive(Debug, Serialize, ToSchema)]
pub struct ConnectionsBody {
    pub open_files: crate::listeners::OpenFiles,
    pub listeners: Vec<crate::listeners::ListenerStats>,
}

/// `GET /api/robot`.
#[derive(Debug, Serialize, ToSchema)]
pub struct RobotBody {
    pub config: String,
    pub root_link: String,
    pub end_effector_link: String,
    pub joints: Vec<JointBody>,
    pub ik_tolerance: f64,
    /// Every URDF joint, parents first: what a 3D view draws the robot from.
    pub tree: Vec<TreeJointBody>,
    /// The tool frame relative to `end_effector_link`.
    pub tool: FrameBody,
}

/// A rigid transform: translation (m) and unit quaternion `[x, y, z, w]`.
#[derive(Debug, Serialize, ToSchema)]
pub struct FrameBody {
    pub xyz: [f64; 3],
    pub quat_xyzw: [f64; 4],
}

impl FrameBody {
    pub fn of(p: &ilc_core::kinematics::Pose) -> FrameBody {
        let t = p.translation.vector;
        let q = p.rotation.coords;
        FrameBody {
            xyz: [t.x, t.y, t.z],
            quat_xyzw: [q.x, q.y, q.z, q.w],
        }
    }
}

/// How a tree joint moves its child.
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MotionBody {
    Fixed,
    Revolute,
    Prismatic,
}

/// One URDF joint: `parent_from_child = origin · motion(q)`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TreeJointBody {
    pub name: String,
    pub parent: String,
    pub child: String,
    pub origin: FrameBody,
    pub motion: MotionBody,
    pub axis: [f64; 3],
    /// Index into `joints` (the controlled joints, command order), if controlled.
    pub controlled: Option<usize>,
    /// The position a joint that is not controlled holds.
    pub reference: f64,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct JointBody {
    pub name: String,
    /// `null` for an unlimited (continuous) joint.
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    /// How close to a limit counts as near it (rad or m): 5 % of the range
    /// or 0.05, whichever is larger; `null` for an unlimited joint.
    pub near_limit_margin: Option<f64>,
    pub velocity_limit: Option<f64>,
    pub reference: f64,
    pub weight: f64,
}

/// One entry of `GET /api/tasks`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TaskBody {
    pub name: String,
    pub description: String,
    /// `null` for `custom`: the points say.
    pub duration_s: Option<f64>,
}

/// `POST /api/control/take` and `/release`.
#[derive(Debug, Serialize, ToSchema)]
pub struct ControlBody {
    pub control_holder: Option<String>,
    /// Whom control was taken from (idle or forced takeover).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub taken_from: Option<String>,
}

/// `POST /api/ws-ticket`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TicketBody {
    pub ticket: String,
    pub expires_in_s: u64,
}

/// `POST /api/estop` and `/api/estop/reset`.
#[derive(Debug, Serialize, ToSchema)]
pub struct EstopBody {
    pub estop_latched: bool,
    /// Who pressed it (the e-stop only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub by: Option<String>,
}

/// `POST …/approve`: the trial is on its way to the robot.
#[derive(Debug, Serialize, ToSchema)]
pub struct ApprovedBody {
    /// Always `executing`.
    pub state: crate::session::SessionState,
}

/// `GET …/trials/{trial}`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TrialBody {
    pub joint_names: Vec<String>,
    /// `[x, y, z, qx, qy, qz, qw]` per executed sample.
    pub reference_poses: Vec<[f64; 7]>,
    pub data: TrialData,
}
