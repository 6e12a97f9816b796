//! REST handlers: parse, call the console, serialise.

use axum::Json;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::AppState;
use super::bodies::{
    ApprovedBody, ConnectionsBody, ControlBody, ErrorBody, EstopBody, FrameBody, JointBody, MotionBody, RobotBody,
    StatusBody, TaskBody, TicketBody, TreeJointBody, TrialBody,
};
use super::downloads::{DOWNLOADS, stream};
use super::error::ApiError;
use super::extract::{Body, Caller, OptionalBody, Params};
use super::responses::{
    Binary, Conflict, DownloadsBusy, JsonBody, Malformed, NoSuchSession, OperatorsOnly, OutOfBounds, RenderUnavailable,
    TooLarge, TooManyDownloads, Unauthorized,
};
use crate::journal::JournalRow;
use crate::session::{CreateSession, Preview, RestoreFailure, SessionView, SettingsPatch, TrialMeta};
use axum::extract::State;
use ilc_core::kinematics::pose_error;

type ApiResult<T> = Result<T, ApiError>;

/// Runs `f` on a blocking thread at bulk priority (nice 10): slow work
/// never holds a runtime thread, and yields the CPU to the ones answering.
pub(super) async fn blocking<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> ApiResult<T> {
    tokio::task::spawn_blocking(move || {
        crate::trial::bulk_priority();
        f()
    })
    .await
    .map_err(|_| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "worker failed"))
}

/// Session ids the API documents (and the journal filter checks).
pub const MAX_SESSION_ID: u64 = i32::MAX as u64;

/// Plots rendered at once. Each 4096² plot needs about 200 MB (target,
/// read-back and PNG); two keep a burst under half a gigabyte.
pub const MAX_RENDERS: usize = 2;
/// Renders that may wait for a slot (they allocate nothing while waiting);
/// beyond it, and after [`RENDER_WAIT`], the answer is 503.
pub const MAX_WAITING_RENDERS: usize = 32;
pub const RENDER_WAIT: std::time::Duration = std::time::Duration::from_secs(30);

static RENDERS: tokio::sync::Semaphore = tokio::sync::Semaphore::const_new(MAX_RENDERS);
static WAITING: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// A render slot, taken before anything is allocated for the plot.
pub(super) async fn render_slot() -> ApiResult<tokio::sync::SemaphorePermit<'static>> {
    use std::sync::atomic::Ordering;
    let busy = || {
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "busy",
            format!("{MAX_RENDERS} plots are rendering and {MAX_WAITING_RENDERS} wait; retry in a moment"),
        )
    };
    if WAITING.fetch_add(1, Ordering::SeqCst) >= MAX_WAITING_RENDERS {
        WAITING.fetch_sub(1, Ordering::SeqCst);
        return Err(busy());
    }
    let permit = tokio::time::timeout(RENDER_WAIT, RENDERS.acquire()).await;
    WAITING.fetch_sub(1, Ordering::SeqCst);
    match permit {
        Ok(Ok(p)) => Ok(p),
        _ => Err(busy()),
    }
}

pub async fn not_found() -> ApiError {
    ApiError::not_found("no such endpoint; see /api/openapi.json")
}

#[utoipa::path(
    get,
    path = "/api/status", operation_id = "get_status", tag = "status",
    summary = "Console status",
    responses(
        (status = 200, description = "the caller, hardware, control, e-stop and restore failures", body = StatusBody),
        Unauthorized
    ),
    security(("bearer" = []))
)]
pub async fn status(State(s): State<AppState>, Caller(p): Caller) -> Json<StatusBody> {
    let c = &s.console;
    let (audit_dropped, journal_dropped) = c.journal_dropped();
    Json(StatusBody {
        caller: p,
        hardware: c.hardware_status(),
        control_holder: c.control_holder(),
        estop_latched: c.estop_latched(),
        estop_to_hold_ms: c.last_estop_to_hold_ms(),
        estop_port: s.estop_port,
        trial_running: c.trial_running(),
        sessions: c.session_count(),
        restore_failures: c.restore_failures().to_vec(),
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
    ),
    security(("bearer" = []))
)]
pub async fn robot(State(s): State<AppState>, Caller(_): Caller) -> Json<RobotBody> {
    let r = s.console.robot();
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
    ),
    security(("bearer" = []))
)]
pub async fn tasks(State(s): State<AppState>, Caller(_): Caller) -> Json<Vec<TaskBody>> {
    let r = s.console.robot();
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

/// Reasons (for a forced takeover, a rejection) are journalled and shown:
/// at most this many characters.
pub const MAX_REASON_CHARS: usize = 500;

fn check_reason(reason: Option<&str>) -> ApiResult<()> {
    if reason.is_some_and(|r| r.chars().count() > MAX_REASON_CHARS) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            format!("reason: at most {MAX_REASON_CHARS} characters"),
        ));
    }
    Ok(())
}

#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TakeControlBody {
    /// Take control from another operator now; needs `reason`.
    #[serde(default)]
    pub force: bool,
    /// Why (journalled and broadcast).
    #[schema(max_length = 500)]
    pub reason: Option<String>,
}

#[utoipa::path(
    post,
    path = "/api/control/take", operation_id = "take_control", tag = "control",
    summary = "Take the control lease",
    request_body = Option<TakeControlBody>,
    responses(
        (status = 200, description = "control taken; `taken_from` after a takeover", body = ControlBody),
        Malformed,
        Unauthorized,
        OperatorsOnly,
        Conflict,
        TooLarge,
        OutOfBounds
    ),
    security(("bearer" = []))
)]
pub async fn take_control(
    State(s): State<AppState>,
    Caller(p): Caller,
    OptionalBody(body): OptionalBody<TakeControlBody>,
) -> ApiResult<Json<ControlBody>> {
    check_reason(body.reason.as_deref())?;
    let force = body.force.then(|| body.reason.as_deref().unwrap_or(""));
    let force = force.map(str::to_owned);
    let caller = p.clone();
    // The journal entry is on disk before the answer: off the async workers.
    let how = blocking(move || s.console.take_control(&caller, force.as_deref())).await??;
    let taken_from = match how {
        crate::access::Takeover::Free => None,
        crate::access::Takeover::FromIdle { previous } | crate::access::Takeover::Forced { previous, .. } => {
            Some(previous)
        }
    };
    Ok(Json(ControlBody {
        control_holder: Some(p.name),
        taken_from,
    }))
}

/// `?for=` of `POST /api/ws-ticket`.
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct TicketQuery {
    /// `events` (default): `/api/ws` or `/foxglove`; `foxglove`: `/foxglove`
    /// only (a link handed to Foxglove's app opens nothing else).
    #[serde(rename = "for")]
    #[param(rename = "for", inline)]
    pub purpose: Option<crate::access::TicketPurpose>,
}

/// A single-use ticket for `GET /api/ws?ticket=…` or `/foxglove?ticket=…`, valid for 30 s.
#[utoipa::path(
    post,
    path = "/api/ws-ticket", operation_id = "create_ws_ticket", tag = "events",
    summary = "WebSocket ticket",
    params(TicketQuery),
    responses(
        (status = 200, description = "a single-use WebSocket ticket valid for 30 s (a caller's 32 newest are kept)", body = TicketBody),
        Malformed,
        Unauthorized
    ),
    security(("bearer" = []))
)]
pub async fn ws_ticket(
    State(s): State<AppState>,
    headers: axum::http::HeaderMap,
    extensions: axum::http::Extensions,
    q: Result<axum::extract::Query<TicketQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Json<TicketBody>> {
    // How the caller got in goes with the ticket: its socket is checked against it.
    let (p, via) = super::extract::identify(&s, &headers, &axum::http::Method::POST, &extensions)?;
    // The only parameter is `for` (`events` or `foxglove`); serde names any other.
    let q = q.map_err(|e| ApiError::bad_request(format!("query: {}", e.body_text())))?;
    let purpose = q.0.purpose.unwrap_or(crate::access::TicketPurpose::Events);
    Ok(Json(TicketBody {
        ticket: s.console.ws_ticket(&p, via, purpose),
        expires_in_s: crate::access::TICKET_LIFETIME.as_secs(),
    }))
}

#[utoipa::path(
    post,
    path = "/api/control/release", operation_id = "release_control", tag = "control",
    summary = "Release control",
    responses(
        (status = 200, description = "control released", body = ControlBody),
        Unauthorized,
        OperatorsOnly,
        Conflict
    ),
    security(("bearer" = []))
)]
pub async fn release_control(State(s): State<AppState>, Caller(p): Caller) -> ApiResult<Json<ControlBody>> {
    // The journal entry is on disk before the answer: off the async workers.
    blocking(move || s.console.release_control(&p)).await??;
    Ok(Json(ControlBody {
        control_holder: None,
        taken_from: None,
    }))
}

#[utoipa::path(
    post,
    path = "/api/estop", operation_id = "emergency_stop", tag = "control",
    summary = "Emergency stop (any role)",
    responses(
        (status = 200, description = "the e-stop is latched and the robot holds", body = EstopBody),
        Unauthorized
    ),
    security(("bearer" = []))
)]
pub async fn estop(State(s): State<AppState>, Caller(p): Caller) -> Json<EstopBody> {
    s.console.emergency_stop(&p);
    Json(EstopBody {
        estop_latched: true,
        by: Some(p.name),
    })
}

#[utoipa::path(
    post,
    path = "/api/estop/reset", operation_id = "reset_emergency_stop", tag = "control",
    summary = "Reset the e-stop",
    responses(
        (status = 200, description = "the e-stop is released", body = EstopBody),
        Unauthorized,
        OperatorsOnly,
        Conflict
    ),
    security(("bearer" = []))
)]
pub async fn reset_estop(State(s): State<AppState>, Caller(p): Caller) -> ApiResult<Json<EstopBody>> {
    // The journal entry is on disk before the answer: off the async workers.
    blocking(move || s.console.reset_emergency_stop(&p)).await??;
    Ok(Json(EstopBody {
        estop_latched: false,
        by: None,
    }))
}

#[utoipa::path(
    get,
    path = "/api/sessions", operation_id = "list_sessions", tag = "sessions",
    summary = "Sessions",
    responses(
        (status = 200, description = "every session, runnable and read-only", body = Vec<SessionView>),
        Unauthorized
    ),
    security(("bearer" = []))
)]
pub async fn list_sessions(State(s): State<AppState>, Caller(_): Caller) -> ApiResult<Response> {
    let c = s.console.clone();
    // A custom task's rows are in its view: serialised off the async workers.
    let json = blocking(move || serde_json::to_vec(&c.sessions())).await?;
    let json = json.map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string()))?;
    Ok(([(header::CONTENT_TYPE, "application/json")], json).into_response())
}

#[utoipa::path(
    post,
    path = "/api/sessions", operation_id = "create_session", tag = "sessions",
    summary = "Start a session",
    request_body = CreateSession,
    responses(
        (status = 201, description = "the new session", body = SessionView),
        Malformed,
        Unauthorized,
        OperatorsOnly,
        Conflict,
        JsonBody,
        OutOfBounds,
        RenderUnavailable
    ),
    security(("bearer" = []))
)]
pub async fn create_session(
    State(s): State<AppState>,
    Caller(p): Caller,
    Body(req): Body<CreateSession>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    let view = blocking(move || c.create_session(&p, req)).await??;
    Ok((StatusCode::CREATED, Json(view)).into_response())
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}", operation_id = "get_session", tag = "sessions",
    summary = "A session",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    responses(
        (status = 200, description = "the session", body = SessionView),
        Malformed,
        Unauthorized,
        NoSuchSession
    ),
    security(("bearer" = []))
)]
pub async fn get_session(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<u64>,
) -> ApiResult<Json<SessionView>> {
    Ok(Json(s.console.session(id)?))
}

#[utoipa::path(
    patch,
    path = "/api/sessions/{id}/settings", operation_id = "update_session_settings", tag = "sessions",
    summary = "Change settings between trials",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    request_body = SettingsPatch,
    responses(
        (status = 200, description = "the session with the change recorded", body = SessionView),
        Malformed,
        Unauthorized,
        OperatorsOnly,
        NoSuchSession,
        Conflict,
        JsonBody,
        OutOfBounds,
        RenderUnavailable
    ),
    security(("bearer" = []))
)]
pub async fn update_settings(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params(id): Params<u64>,
    Body(patch): Body<SettingsPatch>,
) -> ApiResult<Json<SessionView>> {
    let c = s.console.clone();
    Ok(Json(blocking(move || c.update_settings(&p, id, patch)).await??))
}

#[utoipa::path(
    post,
    path = "/api/sessions/{id}/plan", operation_id = "plan_trial", tag = "trials",
    summary = "Plan the next trial",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    responses(
        (status = 200, description = "the next command, awaiting approval", body = Preview),
        Malformed,
        Unauthorized,
        OperatorsOnly,
        NoSuchSession,
        Conflict,
        OutOfBounds,
        RenderUnavailable
    ),
    security(("bearer" = []))
)]
pub async fn plan(State(s): State<AppState>, Caller(p): Caller, Params(id): Params<u64>) -> ApiResult<Json<Preview>> {
    let c = s.console.clone();
    Ok(Json(blocking(move || c.plan(&p, id)).await??))
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/pending", operation_id = "get_pending_plan", tag = "trials",
    summary = "The pending command",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    responses(
        (status = 200, description = "the command awaiting approval", body = Preview),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict
    ),
    security(("bearer" = []))
)]
pub async fn pending(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<u64>,
) -> ApiResult<Json<Preview>> {
    Ok(Json(s.console.pending(id)?))
}

#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ApproveBody {
    /// The `plan_id` of the preview the operator reviewed: the hash of the
    /// exact joint command. Missing or stale (another plan is pending): 409.
    pub plan_id: Option<crate::learning::PlanId>,
    /// Learn from the trial even if mocap lost too many samples.
    #[serde(default)]
    pub learn_despite_gaps: bool,
}

#[utoipa::path(
    post,
    path = "/api/sessions/{id}/approve", operation_id = "approve_plan", tag = "trials",
    summary = "Approve the pending command",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    request_body = Option<ApproveBody>,
    responses(
        (status = 202, description = "approved: the trial runs", body = ApprovedBody),
        Malformed,
        Unauthorized,
        OperatorsOnly,
        NoSuchSession,
        Conflict,
        TooLarge,
        OutOfBounds,
        RenderUnavailable
    ),
    security(("bearer" = []))
)]
pub async fn approve(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params(id): Params<u64>,
    OptionalBody(body): OptionalBody<ApproveBody>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    blocking(move || c.approve(&p, id, body.plan_id.as_ref(), body.learn_despite_gaps)).await??;
    Ok((
        StatusCode::ACCEPTED,
        Json(ApprovedBody {
            state: crate::session::SessionState::Executing,
        }),
    )
        .into_response())
}

#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RejectBody {
    /// Why (journalled and in the report).
    #[schema(max_length = 500)]
    pub reason: Option<String>,
}

/// The order of `GET /api/journal`'s rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JournalOrder {
    Newest,
    Oldest,
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct JournalQuery {
    /// Only this session's entries.
    #[param(minimum = 0, maximum = 2147483647)]
    pub session: Option<u64>,
    /// Only entries of this kind (`audit`, `approved`, `emergency_stop`, …).
    pub kind: Option<crate::journal::EntryKind>,
    /// At most this many entries (default 1000).
    #[param(minimum = 1, maximum = 10000)]
    pub limit: Option<usize>,
    /// `newest` (default): newest first; `oldest`: oldest first.
    #[param(inline)]
    pub order: Option<JournalOrder>,
    /// Only entries before this `seq`: pass the last row's `seq` for the next page.
    #[param(minimum = 1)]
    pub before: Option<i64>,
}

/// The durable journal: approvals, trials, e-stops, control changes.
#[utoipa::path(
    get,
    path = "/api/journal", operation_id = "list_journal", tag = "journal",
    summary = "The journal (audit log included)",
    params(JournalQuery),
    responses(
        (status = 200, description = "journal entries, newest last", body = Vec<JournalRow>),
        Malformed,
        Unauthorized,
        OutOfBounds
    ),
    security(("bearer" = []))
)]
pub async fn journal(
    State(s): State<AppState>,
    Caller(_): Caller,
    query: Result<axum::extract::Query<JournalQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Json<Vec<JournalRow>>> {
    let axum::extract::Query(q) = query.map_err(|e| ApiError::bad_request(e.body_text()))?;
    if q.session.is_some_and(|id| id > MAX_SESSION_ID) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            format!("session: at most {MAX_SESSION_ID}"),
        ));
    }
    let limit = q.limit.unwrap_or(1000);
    if !(1..=10_000).contains(&limit) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            "limit: must be between 1 and 10000",
        ));
    }
    if q.before.is_some_and(|b| b < 1) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            "before: a seq is 1 or more",
        ));
    }
    let page = crate::journal::Page {
        limit,
        newest_first: q.order != Some(JournalOrder::Oldest),
        before: q.before,
    };
    let c = s.console.clone();
    let rows = blocking(move || c.journal_page(q.session, q.kind, page)).await??;
    Ok(Json(rows))
}

#[utoipa::path(
    get,
    path = "/api/restore-failures", operation_id = "list_restore_failures", tag = "status",
    summary = "Restore failures",
    responses(
        (status = 200, description = "stored sessions that could not be restored", body = Vec<RestoreFailure>),
        Unauthorized
    ),
    security(("bearer" = []))
)]
pub async fn restore_failures(State(s): State<AppState>, Caller(_): Caller) -> Json<Vec<RestoreFailure>> {
    Json(s.console.restore_failures().to_vec())
}

#[utoipa::path(
    post,
    path = "/api/sessions/{id}/reject", operation_id = "reject_plan", tag = "trials",
    summary = "Reject the pending command",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    request_body = Option<RejectBody>,
    responses(
        (status = 200, description = "the plan is dropped", body = SessionView),
        Malformed,
        Unauthorized,
        OperatorsOnly,
        NoSuchSession,
        Conflict,
        TooLarge,
        OutOfBounds
    ),
    security(("bearer" = []))
)]
pub async fn reject(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params(id): Params<u64>,
    OptionalBody(body): OptionalBody<RejectBody>,
) -> ApiResult<Json<SessionView>> {
    check_reason(body.reason.as_deref())?;
    let c = s.console.clone();
    Ok(Json(blocking(move || c.reject(&p, id, body.reason)).await??))
}

#[utoipa::path(
    post,
    path = "/api/sessions/{id}/abort", operation_id = "abort_trial", tag = "trials",
    summary = "Abort the running trial",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    responses(
        (status = 200, description = "the trial stops and the robot holds", body = SessionView),
        Malformed,
        Unauthorized,
        OperatorsOnly,
        NoSuchSession,
        Conflict
    ),
    security(("bearer" = []))
)]
pub async fn abort(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params(id): Params<u64>,
) -> ApiResult<Json<SessionView>> {
    let c = s.console.clone();
    Ok(Json(blocking(move || c.abort(&p, id)).await??))
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/trials", operation_id = "list_trials", tag = "trials",
    summary = "Trials",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    responses(
        (status = 200, description = "every trial of the session", body = Vec<TrialMeta>),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict
    ),
    security(("bearer" = []))
)]
pub async fn trials(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<u64>,
) -> ApiResult<Json<Vec<TrialMeta>>> {
    Ok(Json(s.console.trials(id)?))
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/trials/{trial}", operation_id = "get_trial", tag = "trials",
    summary = "A trial's data",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647), ("trial" = usize, Path, description = "trial number", minimum = 1, maximum = 1000)),
    responses(
        (status = 200, description = "one trial's recorded data", body = TrialBody),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        TooManyDownloads, DownloadsBusy
    ),
    security(("bearer" = []))
)]
pub async fn trial_json(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params((id, trial)): Params<(u64, usize)>,
) -> ApiResult<Response> {
    let slot = DOWNLOADS.take(&p)?;
    let c = s.console.clone();
    let (data, names, reference) = blocking(move || c.trial_data(id, trial)).await??;
    // Serialised on the download's own thread, streamed as it is written.
    let body = stream(slot, "trial.json", move |out| {
        let n = data.times_s.len();
        let reference_poses = reference[..n.min(reference.len())]
            .iter()
            .map(|p| {
                let t = p.translation.vector;
                let q = p.rotation.coords;
                [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
            })
            .collect();
        let body = TrialBody {
            joint_names: names,
            reference_poses,
            data,
        };
        serde_json::to_writer(out, &body).map_err(std::io::Error::other)
    });
    Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/trials/{trial}/data.csv", operation_id = "download_trial_csv", tag = "trials",
    summary = "A trial as CSV",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647), ("trial" = usize, Path, description = "trial number", minimum = 1, maximum = 1000)),
    responses(
        (status = 200, description = "the trial as CSV, one row per sample", body = String, content_type = "text/csv"),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        TooManyDownloads, DownloadsBusy
    ),
    security(("bearer" = []))
)]
pub async fn trial_csv(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params((id, trial)): Params<(u64, usize)>,
) -> ApiResult<Response> {
    let slot = DOWNLOADS.take(&p)?;
    let c = s.console.clone();
    let (data, names, reference) = blocking(move || c.trial_data(id, trial)).await??;
    let body = stream(slot, "data.csv", move |out| write_csv(out, &data, &names, &reference));
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], body).into_response())
}

/// A trial as CSV, one row per sample, written as it goes.
fn write_csv(
    out: &mut impl std::io::Write,
    data: &crate::recording::TrialData,
    names: &[String],
    reference: &[ilc_core::kinematics::Pose],
) -> std::io::Result<()> {
    let mut header: Vec<String> = vec!["t".into()];
    header.extend(names.iter().map(|n| format!("cmd_{n}")));
    header.extend(names.iter().map(|n| format!("meas_{n}")));
    for prefix in ["ref", "act"] {
        header.extend(
            ["x", "y", "z", "qx", "qy", "qz", "qw"]
                .iter()
                .map(|c| format!("{prefix}_{c}")),
        );
    }
    header.extend(
        ["e_x", "e_y", "e_z", "e_rx", "e_ry", "e_rz", "mocap_gap"]
            .iter()
            .map(|s| s.to_string()),
    );
    writeln!(out, "{}", header.join(","))?;
    // Stored data are checked, not trusted: rows stop at the shortest series.
    let n = data
        .times_s
        .len()
        .min(data.commanded.len())
        .min(data.measured_joints.len())
        .min(reference.len());
    for (j, r) in reference.iter().enumerate().take(n) {
        let mut row: Vec<String> = vec![format!("{:.6}", data.times_s[j])];
        row.extend(data.commanded[j].iter().map(|v| v.to_string()));
        row.extend(data.measured_joints[j].iter().map(|v| v.to_string()));
        let t = r.translation.vector;
        let q = r.rotation.coords;
        row.extend([t.x, t.y, t.z, q.x, q.y, q.z, q.w].iter().map(|v| v.to_string()));
        match data.measured_poses.as_ref().and_then(|p| p.get(j)) {
            Some(&a) => {
                row.extend(a.iter().map(|v| v.to_string()));
                let act = ilc_core::kinematics::pose_from_xyz_quat([a[0], a[1], a[2]], [a[3], a[4], a[5], a[6]])
                    .unwrap_or(*r);
                row.extend(pose_error(r, &act).iter().map(|v| v.to_string()));
                row.push(
                    data.mocap_gap
                        .as_ref()
                        .and_then(|g| g.get(j).copied())
                        .unwrap_or(true)
                        .to_string(),
                );
            }
            None => row.extend(std::iter::repeat_n(String::new(), 13).chain(["true".to_string()])),
        }
        writeln!(out, "{}", row.join(","))?;
    }
    Ok(())
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/trials/{trial}/recording.mcap", operation_id = "download_trial_recording", tag = "trials",
    summary = "A trial's recording",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647), ("trial" = usize, Path, description = "trial number", minimum = 1, maximum = 1000)),
    responses(
        (status = 200, description = "the trial's MCAP recording, streamed", body = inline(Binary), content_type = "application/octet-stream"),
        Malformed,
        Unauthorized,
        NoSuchSession,
        TooManyDownloads,
        DownloadsBusy
    ),
    security(("bearer" = []))
)]
pub async fn trial_mcap(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params((id, trial)): Params<(u64, usize)>,
) -> ApiResult<Response> {
    let slot = DOWNLOADS.take(&p)?;
    let path = s.console.trial_recording(id, trial)?;
    let file = blocking(move || std::fs::File::open(&path))
        .await?
        .map_err(|_| ApiError::not_found(format!("trial {trial} of session {id} has no recording")))?;
    let name = format!("attachment; filename=\"session-{id}-trial-{trial:03}.mcap\"");
    // Streamed in chunks like every download: a long recording is never
    // held in memory, and a client that stops reading is dropped.
    let body = stream(slot, "recording.mcap", move |out| {
        let mut file = file;
        std::io::copy(&mut file, out).map(|_| ())
    });
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_DISPOSITION, name),
        ],
        body,
    )
        .into_response())
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct PlotQuery {
    /// Pixels (default 1200).
    #[param(minimum = 64, maximum = 4096)]
    pub width: Option<u32>,
    /// Pixels (default 800).
    #[param(minimum = 64, maximum = 4096)]
    pub height: Option<u32>,
    /// Text and line scale (default 96).
    #[param(minimum = 48, maximum = 600)]
    pub dpi: Option<f32>,
    /// Trial to show against trial 1 (default: the best).
    #[param(minimum = 1, maximum = 1000)]
    pub trial: Option<usize>,
}

/// The `{file}` of the plot route, for the document: one name per
/// [`PlotKind`](crate::plots::PlotKind), so the list cannot drift.
pub struct PlotFile;

impl utoipa::PartialSchema for PlotFile {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ObjectBuilder, Type};
        ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some(crate::plots::PlotKind::ALL.map(|k| format!("{}.png", k.name()))))
            .into()
    }
}

impl utoipa::ToSchema for PlotFile {}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/plots/{file}", operation_id = "render_session_plot", tag = "plots",
    summary = "A plot",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647), ("file" = PlotFile, Path, description = "the plot"), PlotQuery),
    responses(
        (status = 200, description = "the plot, rendered on the GPU (or llvmpipe)", content((Binary = "image/png"), (Binary = "application/octet-stream"))),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        OutOfBounds,
        RenderUnavailable
    ),
    security(("bearer" = []))
)]
pub async fn plot_png(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params((id, file)): Params<(u64, String)>,
    query: Result<axum::extract::Query<PlotQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let axum::extract::Query(q) = query.map_err(|e| ApiError::bad_request(e.body_text()))?;
    // An unknown plot is a resource that does not exist: 404, naming the kinds.
    let kind = file
        .strip_suffix(".png")
        .and_then(crate::plots::PlotKind::parse)
        .ok_or_else(|| {
            let names: Vec<String> = crate::plots::PlotKind::ALL
                .iter()
                .map(|k| format!("{}.png", k.name()))
                .collect();
            ApiError::not_found(format!("no plot `{file}`; plots: {}", names.join(", ")))
        })?;
    let (w, h, dpi) = (q.width.unwrap_or(1200), q.height.unwrap_or(800), q.dpi.unwrap_or(96.0));
    if !(64..=4096).contains(&w) || !(64..=4096).contains(&h) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            "width and height must be between 64 and 4096 px",
        ));
    }
    if !(48.0..=600.0).contains(&dpi) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            "dpi must be between 48 and 600",
        ));
    }
    let c = s.console.clone();
    let slot = render_slot().await?;
    let png = blocking(move || -> Result<Vec<u8>, crate::error::ConsoleError> {
        let _slot = slot;
        let data = c.plot_data(id, q.trial)?;
        c.render_png(&crate::plots::figure(kind, &data, w, h, dpi))
    })
    .await??;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/report.html", operation_id = "get_session_report", tag = "reports",
    summary = "The session report",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    responses(
        (status = 200, description = "a self-contained HTML report", body = String, content_type = "text/html"),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        RenderUnavailable
    ),
    security(("bearer" = []))
)]
pub async fn report_html(State(s): State<AppState>, Caller(_): Caller, Params(id): Params<u64>) -> ApiResult<Response> {
    let c = s.console.clone();
    let slot = render_slot().await?;
    let built = blocking(move || {
        let _slot = slot;
        c.report(id)
    })
    .await??;
    Ok(report_page(built.html))
}

/// A report page (session, calibration, comparison): self-contained, with
/// inline style and embedded images and no script, which its policy says.
pub(super) fn report_page(html: String) -> Response {
    let csp = "default-src 'none'; style-src 'unsafe-inline'; img-src data:; frame-ancestors 'none'";
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CONTENT_SECURITY_POLICY, csp),
        ],
        html,
    )
        .into_response()
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/bundle.zip", operation_id = "download_session_bundle", tag = "reports",
    summary = "The session bundle",
    params(("id" = u64, Path, description = "session id", minimum = 0, maximum = 2147483647)),
    responses(
        (status = 200, description = "report, summary, learned command and recordings as a streamed ZIP (ZIP64 past 4 GiB)", content((Binary = "application/zip"), (Binary = "application/octet-stream"))),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        RenderUnavailable,
        TooManyDownloads
    ),
    security(("bearer" = []))
)]
pub async fn bundle_zip(State(s): State<AppState>, Caller(p): Caller, Params(id): Params<u64>) -> ApiResult<Response> {
    let download = DOWNLOADS.take(&p)?;
    let c = s.console.clone();
    let slot = render_slot().await?;
    // The report and its plots are rendered first (a render slot held);
    // the archive, recordings included, is then streamed chunk by chunk.
    let entries = blocking(
        move || -> Result<Vec<crate::report::BundleEntry>, crate::error::ConsoleError> {
            let _slot = slot;
            let built = c.report(id)?;
            let mut entries = vec![crate::report::BundleEntry::bytes(
                "report.html",
                built.html.into_bytes(),
            )];
            entries.extend(built.files);
            Ok(entries)
        },
    )
    .await??;
    let body = stream(download, "bundle.zip", move |out| {
        crate::report::write_zip(&entries, out).map(|_| ())
    });
    let name = format!("attachment; filename=\"session-{id}.zip\"");
    Ok((
        [
            (header::CONTENT_TYPE, "application/zip".to_string()),
            (header::CONTENT_DISPOSITION, name),
        ],
        body,
    )
        .into_response())
}

#[utoipa::path(
    get,
    path = "/api/registration", operation_id = "get_registration", tag = "registration",
    summary = "Mocap registration in progress",
    responses(
        (status = 200, description = "held poses captured, and the registration once they determine it", body = crate::registration::RegistrationView),
        Unauthorized
    ),
    security(("bearer" = []))
)]
pub async fn registration(
    State(s): State<AppState>,
    Caller(_): Caller,
) -> ApiResult<Json<crate::registration::RegistrationView>> {
    let c = s.console.clone();
    // The solve is small (a few poses, 12 unknowns) but not free: off the runtime.
    Ok(Json(blocking(move || c.registration()).await?))
}

#[utoipa::path(
    post,
    path = "/api/registration/poses", operation_id = "capture_registration_pose", tag = "registration",
    summary = "Capture a held pose for registration",
    description = "Between trials, with the robot holding still: averages the measured joints and the mocap rigid body over half a second. Nothing is commanded.",
    responses(
        (status = 201, description = "captured; the registration from the poses so far", body = crate::registration::RegistrationView),
        Unauthorized,
        OperatorsOnly,
        (status = 409, description = "no control, the e-stop latched, a trial running, or the capture failed (robot moving, tool untracked)", body = ErrorBody),
        (status = 422, description = "64 held poses already", body = ErrorBody)
    ),
    security(("bearer" = []))
)]
pub async fn capture_registration_pose(State(s): State<AppState>, Caller(p): Caller) -> ApiResult<Response> {
    let c = s.console.clone();
    let view = blocking(move || c.capture_registration_pose(&p)).await??;
    Ok((StatusCode::CREATED, Json(view)).into_response())
}

#[utoipa::path(
    delete,
    path = "/api/registration/poses", operation_id = "clear_registration_poses", tag = "registration",
    summary = "Forget the held poses",
    responses(
        (status = 200, description = "cleared", body = crate::registration::RegistrationView),
        Unauthorized,
        OperatorsOnly,
        (status = 409, description = "no control", body = ErrorBody)
    ),
    security(("bearer" = []))
)]
pub async fn clear_registration(
    State(s): State<AppState>,
    Caller(p): Caller,
) -> ApiResult<Json<crate::registration::RegistrationView>> {
    Ok(Json(s.console.clear_registration(&p)?))
}
