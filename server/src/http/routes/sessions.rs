//! Sessions as a resource: list, create, read, change settings, the repeatability floor, notes.

use super::ApiResult;
use super::SessionPath;
use super::blocking;
use crate::http::AppState;
use crate::http::bodies::ErrorBody;
use crate::http::error::ApiError;
use crate::http::extract::{Body, Caller, Holder, Operator, Params};
use crate::http::responses::{
    Conflict, JsonBody, Malformed, NoSuchSession, OperatorsOnly, OutOfBounds, RenderUnavailable, Unauthorized,
};
use crate::ids::SessionId;
use crate::session::FloorView;
use crate::session::{CreateSession, Note, NoteRequest, SessionView, SettingsPatch};
use axum::Json;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

#[utoipa::path(
    get,
    path = "/api/sessions", operation_id = "list_sessions", tag = "sessions",
    summary = "Sessions",
    responses(
        (status = 200, description = "every session, runnable and read-only", body = Vec<SessionView>),
        Unauthorized
    )
)]
pub async fn list_sessions(State(s): State<AppState>, Caller(_): Caller) -> ApiResult<Response> {
    let c = s.console.clone();
    // A custom task's rows are in its view: serialised off the async workers.
    let json = blocking(move || serde_json::to_vec(&c.sessions.views())).await?;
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
    )
)]
pub async fn create_session(
    State(s): State<AppState>,
    Holder(p): Holder,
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
    params(SessionPath),
    responses(
        (status = 200, description = "the session", body = SessionView),
        Malformed,
        Unauthorized,
        NoSuchSession
    )
)]
pub async fn get_session(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<SessionId>,
) -> ApiResult<Json<SessionView>> {
    Ok(Json(s.console.sessions.view(id)?))
}

#[utoipa::path(
    patch,
    path = "/api/sessions/{id}/settings", operation_id = "update_session_settings", tag = "sessions",
    summary = "Change settings between trials",
    params(SessionPath),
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
    )
)]
pub async fn update_settings(
    State(s): State<AppState>,
    Holder(p): Holder,
    Params(id): Params<SessionId>,
    Body(patch): Body<SettingsPatch>,
) -> ApiResult<Json<SessionView>> {
    let c = s.console.clone();
    Ok(Json(blocking(move || c.update_settings(&p, id, patch)).await??))
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/floor", operation_id = "get_session_floor", tag = "sessions",
    summary = "The repeatability floor from the session's repeat trials",
    params(SessionPath),
    responses(
        (status = 200, description = "measured from the last run of completed trials with `repeat` on", body = FloorView),
        (status = 400, description = "malformed path parameter", body = ErrorBody),
        Unauthorized,
        (status = 404, description = "no such session", body = ErrorBody),
        (status = 409, description = "fewer than 2 completed repeat trials, or none tracked in common", body = ErrorBody)
    )
)]
pub async fn session_floor(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<SessionId>,
) -> ApiResult<Json<FloorView>> {
    let c = s.console.clone();
    Ok(Json(blocking(move || c.sessions.session_floor(id)).await??))
}

#[utoipa::path(
    post,
    path = "/api/sessions/{id}/notes", operation_id = "add_session_note", tag = "sessions",
    summary = "Add an operator note to a session or one of its trials",
    params(SessionPath),
    request_body = NoteRequest,
    responses(
        (status = 201, description = "stored with the session (journalled); shown in the report and written to the trial's recording", body = Note),
        (status = 400, description = "malformed path parameter or body", body = ErrorBody),
        Unauthorized,
        OperatorsOnly,
        NoSuchSession,
        (status = 409, description = "the session is read-only", body = ErrorBody),
        JsonBody,
        (status = 422, description = "empty, over 2000 characters, control characters, or 1000 notes already", body = ErrorBody)
    )
)]
pub async fn add_note(
    State(s): State<AppState>,
    Operator(p): Operator,
    Params(id): Params<SessionId>,
    Body(req): Body<NoteRequest>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    let note = blocking(move || c.add_note(&p, id, req)).await??;
    Ok((StatusCode::CREATED, Json(note)).into_response())
}
