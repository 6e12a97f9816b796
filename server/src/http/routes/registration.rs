//! Mocap registration: the held poses and the solve.

use super::ApiResult;
use super::blocking;
use crate::http::AppState;
use crate::http::bodies::ErrorBody;
use crate::http::extract::{Caller, Holder};
use crate::http::responses::{OperatorsOnly, Unauthorized};
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

#[utoipa::path(
    get,
    path = "/api/registration", operation_id = "get_registration", tag = "registration",
    summary = "Mocap registration in progress",
    responses(
        (status = 200, description = "held poses captured, and the registration once they determine it", body = crate::registration::RegistrationView),
        Unauthorized
    )
)]
pub async fn registration(
    State(s): State<AppState>,
    Caller(_): Caller,
) -> ApiResult<Json<crate::registration::RegistrationView>> {
    let c = s.console.clone();
    // The solve is small (a few poses, 12 unknowns) but not free: off the runtime.
    Ok(Json(blocking(move || c.registration.view()).await?))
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
    )
)]
pub async fn capture_registration_pose(State(s): State<AppState>, Holder(p): Holder) -> ApiResult<Response> {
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
    )
)]
pub async fn clear_registration(
    State(s): State<AppState>,
    Holder(p): Holder,
) -> ApiResult<Json<crate::registration::RegistrationView>> {
    Ok(Json(s.console.clear_registration(&p)?))
}
