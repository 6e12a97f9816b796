//! Who drives the robot and stopping it: `POST /api/control/take` and `/release`, `POST /api/estop` and `/api/estop/reset`.

use super::blocking;
use super::{ApiResult, check_reason};
use crate::http::AppState;
use crate::http::bodies::{ControlBody, EstopBody};
use crate::http::extract::{Caller, Holder, Operator, OptionalBody};
use crate::http::responses::{Conflict, Malformed, OperatorsOnly, OutOfBounds, TooLarge, Unauthorized};
use axum::Json;
use axum::extract::State;
use serde::Deserialize;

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
    )
)]
pub async fn take_control(
    State(s): State<AppState>,
    Operator(p): Operator,
    OptionalBody(body): OptionalBody<TakeControlBody>,
) -> ApiResult<Json<ControlBody>> {
    check_reason(body.reason.as_deref())?;
    let force = body.force.then(|| body.reason.as_deref().unwrap_or(""));
    let force = force.map(str::to_owned);
    let caller = p.clone();
    // The journal entry is on disk before the answer: off the async workers.
    let how = blocking(move || s.console.access.take_control(&caller, force.as_deref())).await??;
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

#[utoipa::path(
    post,
    path = "/api/control/release", operation_id = "release_control", tag = "control",
    summary = "Release control",
    responses(
        (status = 200, description = "control released", body = ControlBody),
        Unauthorized,
        OperatorsOnly,
        Conflict
    )
)]
pub async fn release_control(State(s): State<AppState>, Operator(p): Operator) -> ApiResult<Json<ControlBody>> {
    // The journal entry is on disk before the answer: off the async workers.
    blocking(move || s.console.access.release_control(&p)).await??;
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
    )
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
    )
)]
pub async fn reset_estop(State(s): State<AppState>, Holder(p): Holder) -> ApiResult<Json<EstopBody>> {
    // The journal entry is on disk before the answer: off the async workers.
    blocking(move || s.console.reset_emergency_stop(&p)).await??;
    Ok(Json(EstopBody {
        estop_latched: false,
        by: None,
    }))
}
