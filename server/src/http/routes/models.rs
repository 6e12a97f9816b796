//! Calibrated models and the one new sessions use.

use super::ApiResult;
use super::{blocking, report_page};
use crate::calibration::{ModelView, ModelsView};
use crate::http::AppState;
use crate::http::bodies::ErrorBody;
use crate::http::extract::{Body, Caller, Holder, Params};
use crate::http::responses::{JsonBody, OperatorsOnly, Unauthorized};
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

/// `POST /api/models`.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CalibrateBody {
    /// Sessions whose completed trials are the calibration data (1 to 16,
    /// at most 64 trials in all).
    #[serde(deserialize_with = "crate::session::json::integers")]
    #[schema(min_items = 1, max_items = 16, maximum = 2147483647)]
    pub sessions: Vec<u64>,
}

/// `PUT /api/models/active`.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ActiveModelBody {
    /// A calibrated model's id, or null for the robot config's own model.
    #[serde(default, deserialize_with = "crate::session::json::integer")]
    pub model: Option<u32>,
}

#[utoipa::path(
    get,
    path = "/api/models", operation_id = "list_models", tag = "models",
    summary = "Calibrated models and the one new sessions use",
    responses(
        (status = 200, description = "the models kept, and the active one (null: the robot config's)", body = ModelsView),
        Unauthorized
    )
)]
pub async fn models(State(s): State<AppState>, Caller(_): Caller) -> ApiResult<Json<ModelsView>> {
    let c = s.console.clone();
    Ok(Json(blocking(move || c.models.view()).await?))
}

#[utoipa::path(
    post,
    path = "/api/models", operation_id = "calibrate_model", tag = "models",
    summary = "Calibrate the robot from sessions' recorded trials",
    request_body = CalibrateBody,
    responses(
        (status = 201, description = "the new model (not yet active)", body = ModelView),
        (status = 400, description = "malformed body", body = ErrorBody),
        Unauthorized,
        OperatorsOnly,
        (status = 404, description = "no such session", body = ErrorBody),
        (status = 409, description = "no control, or the trials cannot calibrate (too few tracked samples)", body = ErrorBody),
        JsonBody,
        (status = 422, description = "no sessions, more than 16, or more than 64 trials", body = ErrorBody)
    )
)]
pub async fn calibrate(
    State(s): State<AppState>,
    Holder(p): Holder,
    Body(body): Body<CalibrateBody>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    let sessions: Vec<crate::ids::SessionId> = body.sessions.iter().map(|&s| crate::ids::SessionId(s)).collect();
    let view = blocking(move || c.calibrate_sessions(&p, &sessions)).await??;
    Ok((StatusCode::CREATED, Json(view)).into_response())
}

#[utoipa::path(
    put,
    path = "/api/models/active", operation_id = "set_active_model", tag = "models",
    summary = "Switch the model new sessions use",
    request_body = ActiveModelBody,
    responses(
        (status = 200, description = "switched (journalled); sessions already created keep theirs", body = ModelsView),
        (status = 400, description = "malformed body", body = ErrorBody),
        Unauthorized,
        OperatorsOnly,
        (status = 404, description = "no such model", body = ErrorBody),
        (status = 409, description = "no control, or the model controls other joints", body = ErrorBody),
        JsonBody,
        (status = 422, description = "a field of the wrong type, or an unknown field", body = ErrorBody)
    )
)]
pub async fn set_active_model(
    State(s): State<AppState>,
    Holder(p): Holder,
    Body(body): Body<ActiveModelBody>,
) -> ApiResult<Json<ModelsView>> {
    let c = s.console.clone();
    Ok(Json(blocking(move || c.set_active_model(&p, body.model)).await??))
}

#[utoipa::path(
    get,
    path = "/api/models/{id}/report.html", operation_id = "get_model_report", tag = "models",
    summary = "A model's calibration report",
    params(("id" = u32, Path, description = "model id", minimum = 0, maximum = 4294967295u32)),
    responses(
        (status = 200, description = "a self-contained HTML report", body = String, content_type = "text/html"),
        (status = 400, description = "malformed path parameter", body = ErrorBody),
        Unauthorized,
        (status = 404, description = "no such model", body = ErrorBody)
    )
)]
pub async fn model_report(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<u32>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    let html = blocking(move || {
        let path = c.models.report(id)?;
        std::fs::read_to_string(&path)
            .map_err(|e| crate::error::ConsoleError::Storage(format!("{}: {e}", path.display())))
    })
    .await??;
    Ok(report_page(html))
}
