//! The offline tuning sweep: start, read, cancel.

use super::ApiResult;
use super::blocking;
use crate::http::AppState;
use crate::http::bodies::ErrorBody;
use crate::http::extract::{Body, Caller, Holder};
use crate::http::responses::{JsonBody, OperatorsOnly, OutOfBounds, Unauthorized};
use crate::sweep::{SweepRequest, SweepView};
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

#[utoipa::path(
    get,
    path = "/api/sweeps/current", operation_id = "get_sweep", tag = "sweeps",
    summary = "The tuning sweep running or last run",
    responses(
        (status = 200, description = "its progress, and its results once done", body = SweepView),
        Unauthorized,
        (status = 404, description = "no sweep has been started", body = ErrorBody)
    )
)]
pub async fn sweep(State(s): State<AppState>, Caller(_): Caller) -> ApiResult<Json<SweepView>> {
    Ok(Json(s.console.sweeps.view()?))
}

#[utoipa::path(
    post,
    path = "/api/sweeps", operation_id = "start_sweep", tag = "sweeps",
    summary = "Start a tuning sweep on the simulated twin",
    request_body = SweepRequest,
    responses(
        (status = 202, description = "started; progress arrives as `sweep` events", body = SweepView),
        (status = 400, description = "malformed body", body = ErrorBody),
        Unauthorized,
        OperatorsOnly,
        (status = 404, description = "no such model", body = ErrorBody),
        (status = 409, description = "no control, or a sweep is running", body = ErrorBody),
        JsonBody,
        OutOfBounds,
        (status = 503, description = "the simulation section cannot be read, or no thread can start", body = ErrorBody)
    )
)]
pub async fn start_sweep(
    State(s): State<AppState>,
    Holder(p): Holder,
    Body(req): Body<SweepRequest>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    let view = blocking(move || c.start_sweep(&p, req)).await??;
    Ok((StatusCode::ACCEPTED, Json(view)).into_response())
}

#[utoipa::path(
    delete,
    path = "/api/sweeps/current", operation_id = "cancel_sweep", tag = "sweeps",
    summary = "Cancel the running sweep",
    responses(
        (status = 200, description = "asked to stop: sessions running finish, none starts", body = SweepView),
        Unauthorized,
        OperatorsOnly,
        (status = 404, description = "no sweep has been started", body = ErrorBody),
        (status = 409, description = "no control", body = ErrorBody)
    )
)]
pub async fn cancel_sweep(State(s): State<AppState>, Holder(p): Holder) -> ApiResult<Json<SweepView>> {
    Ok(Json(s.console.cancel_sweep(&p)?))
}
