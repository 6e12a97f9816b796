//! A session's trials: plan, the pending plan, approve, reject, abort, list.

use super::SessionPath;
use super::blocking;
use super::{ApiResult, check_reason};
use crate::http::AppState;
use crate::http::bodies::ApprovedBody;
use crate::http::extract::{Caller, Holder, OptionalBody, Params};
use crate::http::responses::{
    Conflict, Malformed, NoSuchSession, OperatorsOnly, OutOfBounds, RenderUnavailable, TooLarge, Unauthorized,
};
use crate::ids::SessionId;
use crate::session::{Preview, SessionView, TrialMeta};
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

#[utoipa::path(
    post,
    path = "/api/sessions/{id}/plan", operation_id = "plan_trial", tag = "trials",
    summary = "Plan the next trial",
    params(SessionPath),
    responses(
        (status = 200, description = "the next command, awaiting approval", body = Preview),
        Malformed,
        Unauthorized,
        OperatorsOnly,
        NoSuchSession,
        Conflict,
        OutOfBounds,
        RenderUnavailable
    )
)]
pub async fn plan(
    State(s): State<AppState>,
    Holder(p): Holder,
    Params(id): Params<SessionId>,
) -> ApiResult<Json<Preview>> {
    let c = s.console.clone();
    Ok(Json(blocking(move || c.plan(&p, id)).await??))
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/pending", operation_id = "get_pending_plan", tag = "trials",
    summary = "The pending command",
    params(SessionPath),
    responses(
        (status = 200, description = "the command awaiting approval", body = Preview),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict
    )
)]
pub async fn pending(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<SessionId>,
) -> ApiResult<Json<Preview>> {
    Ok(Json(s.console.sessions.pending(id)?))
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
    params(SessionPath),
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
    )
)]
pub async fn approve(
    State(s): State<AppState>,
    Holder(p): Holder,
    Params(id): Params<SessionId>,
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

#[utoipa::path(
    post,
    path = "/api/sessions/{id}/reject", operation_id = "reject_plan", tag = "trials",
    summary = "Reject the pending command",
    params(SessionPath),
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
    )
)]
pub async fn reject(
    State(s): State<AppState>,
    Holder(p): Holder,
    Params(id): Params<SessionId>,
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
    params(SessionPath),
    responses(
        (status = 200, description = "the trial stops and the robot holds", body = SessionView),
        Malformed,
        Unauthorized,
        OperatorsOnly,
        NoSuchSession,
        Conflict
    )
)]
pub async fn abort(
    State(s): State<AppState>,
    Holder(p): Holder,
    Params(id): Params<SessionId>,
) -> ApiResult<Json<SessionView>> {
    let c = s.console.clone();
    Ok(Json(blocking(move || c.abort(&p, id)).await??))
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/trials", operation_id = "list_trials", tag = "trials",
    summary = "Trials",
    params(SessionPath),
    responses(
        (status = 200, description = "every trial of the session", body = Vec<TrialMeta>),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict
    )
)]
pub async fn trials(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<SessionId>,
) -> ApiResult<Json<Vec<TrialMeta>>> {
    Ok(Json(s.console.sessions.trials(id)?))
}
