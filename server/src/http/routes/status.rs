//! `GET /api/status`, `/api/robot`, `/api/tasks`, `/api/restore-failures`: what the console and its robot are now.

use crate::http::AppState;
use crate::http::bodies::{
    ConnectionsBody, FrameBody, JointBody, MotionBody, RobotBody, StatusBody, TaskBody, TreeJointBody,
};
use crate::http::extract::Caller;
use crate::http::responses::Unauthorized;
use crate::session::RestoreFailure;
use axum::Json;
use axum::extract::State;

#[utoipa::path(
    get,
    path = "/api/status", operation_id = "get_status", tag = "status",
    summary = "Console status",
    responses(
        (status = 200, description = "the caller, hardware, control, e-stop and restore failures", body = StatusBody),
        Unauthorized
    )
)]
pub async fn status(State(s): State<AppState>, Caller(p): Caller) -> Json<StatusBody> {
    let c = &s.console;
    let (audit_dropped, journal_dropped) = c.journal_dropped();
    Json(StatusBody {
        caller: p,
        hardware: c.control.status(),
        control_holder: c.access.control_holder(),
        estop_latched: c.control.latched(),
        estop_to_hold_ms: c.control.last_estop_to_hold_ms(),
        estop_port: s.estop_port,
        trial_running: c.control.busy(),
        sessions: c.sessions.count(),
        restore_failures: c.sessions.restore_failures().to_vec(),
        viewers: c.events().subscribers(),
        audit_dropped,
        journal_dropped,
        version: env!("CARGO_PKG_VERSION").into(),
        connections: s.listeners.as_ref().map(|l| ConnectionsBody {
            open_files: l.open_files,
            listeners: l.each.iter().map(|c| c.stats()).collect(),
        }),
    })
}

#[utoipa::path(
    get,
    path = "/api/robot", operation_id = "get_robot", tag = "robot",
    summary = "The robot",
    responses(
        (status = 200, description = "the robot model: joints, limits, reference pose, weights", body = RobotBody),
        Unauthorized
    )
)]
pub async fn robot(State(s): State<AppState>, Caller(_): Caller) -> Json<RobotBody> {
    let r = s.console.sessions.robot();
    let finite = |v: f64| v.is_finite().then_some(v);
    let joints = r
        .model
        .joints()
        .iter()
        .zip(r.model.reference())
        .zip(r.model.weights())
        .map(|((j, &reference), &weight)| JointBody {
            name: j.name.clone(),
            lower: finite(j.lower),
            upper: finite(j.upper),
            near_limit_margin: finite(j.near_limit_margin()),
            velocity_limit: j.velocity_limit,
            reference,
            weight,
        })
        .collect();
    Json(RobotBody {
        config: r.path.display().to_string(),
        root_link: r.model.root_link().into(),
        end_effector_link: r.model.end_effector_link().into(),
        joints,
        ik_tolerance: r.ik.tolerance,
        tree: r
            .tree
            .joints
            .iter()
            .map(|j| {
                use ilc_core::kinematics::{JointKind, TreeMotion};
                TreeJointBody {
                    name: j.name.clone(),
                    parent: j.parent.clone(),
                    child: j.child.clone(),
                    origin: FrameBody::of(&j.origin),
                    motion: match j.motion {
                        TreeMotion::Fixed => MotionBody::Fixed,
                        TreeMotion::Moving(JointKind::Revolute) => MotionBody::Revolute,
                        TreeMotion::Moving(JointKind::Prismatic) => MotionBody::Prismatic,
                    },
                    axis: [j.axis.x, j.axis.y, j.axis.z],
                    controlled: j.controlled,
                    reference: j.reference,
                }
            })
            .collect(),
        tool: FrameBody::of(&ilc_core::kinematics::pose_from_xyz_rpy(
            r.config.tool.xyz,
            r.config.tool.rpy,
        )),
    })
}

#[utoipa::path(
    get,
    path = "/api/tasks", operation_id = "list_tasks", tag = "robot",
    summary = "Tasks",
    responses(
        (status = 200, description = "the tasks a session can learn", body = Vec<TaskBody>),
        Unauthorized
    )
)]
pub async fn tasks(State(s): State<AppState>, Caller(_): Caller) -> Json<Vec<TaskBody>> {
    let r = s.console.sessions.robot();
    let task = |name: &str, description: &str, duration_s: Option<f64>| TaskBody {
        name: name.into(),
        description: description.into(),
        duration_s,
    };
    let mut out = vec![];
    if let Some(t) = &r.lemniscate {
        out.push(task(
            "lemniscate",
            "writing task: figure eight in the drawing plane",
            Some(t.duration_s),
        ));
    }
    if let Some(t) = &r.glass {
        out.push(task(
            "glass",
            "glass task: straight fore-aft line, level",
            Some(t.duration_s),
        ));
    }
    out.push(task(
        "custom",
        "timed poses [t, x, y, z, qx, qy, qz, qw] in `points`",
        None,
    ));
    Json(out)
}

#[utoipa::path(
    get,
    path = "/api/restore-failures", operation_id = "list_restore_failures", tag = "status",
    summary = "Restore failures",
    responses(
        (status = 200, description = "stored sessions that could not be restored", body = Vec<RestoreFailure>),
        Unauthorized
    )
)]
pub async fn restore_failures(State(s): State<AppState>, Caller(_): Caller) -> Json<Vec<RestoreFailure>> {
    Json(s.console.sessions.restore_failures().to_vec())
}
