//! One error shape for every failure: `{"error": {"code", "message"}}`.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::json;

use crate::error::ConsoleError;

#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: &'static str,
    pub message: String,
    /// `Retry-After` (s), for a 429.
    pub retry_after_s: Option<u64>,
}

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            code,
            message: message.into(),
            retry_after_s: None,
        }
    }
    pub fn unauthorized() -> ApiError {
        ApiError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "sign in, or send a valid bearer token",
        )
    }
    pub fn bad_request(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::BAD_REQUEST, "bad_request", message)
    }
    pub fn not_found(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::NOT_FOUND, "not_found", message)
    }
}

/// The one place console outcomes become status codes.
impl From<crate::access::AccessError> for ApiError {
    fn from(e: crate::access::AccessError) -> ApiError {
        ConsoleError::from(e).into()
    }
}

impl From<ConsoleError> for ApiError {
    fn from(e: ConsoleError) -> ApiError {
        use crate::access::{AccessError, LeaseError};
        use crate::control::ControlError;
        let message = e.to_string();
        let (status, code) = match &e {
            ConsoleError::Invalid { .. } | ConsoleError::PlanRefused(_) => {
                (StatusCode::UNPROCESSABLE_ENTITY, "invalid")
            }
            ConsoleError::Access(AccessError::Lease(LeaseError::NotOperator) | AccessError::Forbidden(_)) => {
                (StatusCode::FORBIDDEN, "forbidden")
            }
            ConsoleError::Access(AccessError::Unauthenticated(_)) => (StatusCode::UNAUTHORIZED, "unauthorized"),
            ConsoleError::Access(AccessError::SignInsBusy) => {
                return ApiError {
                    retry_after_s: Some(1),
                    ..ApiError::new(StatusCode::TOO_MANY_REQUESTS, "busy", message)
                };
            }
            ConsoleError::Access(AccessError::Throttled { retry_after_s }) => {
                return ApiError {
                    retry_after_s: Some(*retry_after_s),
                    ..ApiError::new(StatusCode::TOO_MANY_REQUESTS, "throttled", message)
                };
            }
            ConsoleError::Access(AccessError::Lease(LeaseError::NoReason)) => {
                (StatusCode::UNPROCESSABLE_ENTITY, "invalid")
            }
            ConsoleError::Access(AccessError::Lease(_)) => (StatusCode::CONFLICT, "no_control"),
            // Converted to `Storage` and `Unavailable` on the way in.
            ConsoleError::Access(AccessError::Storage(_) | AccessError::Unavailable(_)) => {
                (StatusCode::SERVICE_UNAVAILABLE, "unavailable")
            }
            ConsoleError::NoSession(_)
            | ConsoleError::NoTrial { .. }
            | ConsoleError::NoModel(_)
            | ConsoleError::NoSweep => (StatusCode::NOT_FOUND, "not_found"),
            ConsoleError::WrongPhase { .. }
            | ConsoleError::Converged
            | ConsoleError::Control(ControlError::TrialStopping)
            | ConsoleError::NothingPending(_) => (StatusCode::CONFLICT, "conflict"),
            ConsoleError::StalePlan { .. } | ConsoleError::MissingPlanId { .. } => (StatusCode::CONFLICT, "stale_plan"),
            ConsoleError::Control(ControlError::EstopLatched) => (StatusCode::CONFLICT, "estop_latched"),
            ConsoleError::Control(ControlError::LinkNotReady(_)) => (StatusCode::CONFLICT, "link_not_ready"),
            ConsoleError::ReadOnly { .. } => (StatusCode::CONFLICT, "read_only"),
            ConsoleError::Control(ControlError::RobotBusy) => (StatusCode::CONFLICT, "robot_busy"),
            ConsoleError::AutoApprovalWithdrawn => (StatusCode::CONFLICT, "conflict"),
            ConsoleError::Registration(_) => (StatusCode::CONFLICT, "registration"),
            ConsoleError::Calibration(_) => (StatusCode::CONFLICT, "calibration"),
            ConsoleError::Floor(_) => (StatusCode::CONFLICT, "floor"),
            ConsoleError::SweepRunning => (StatusCode::CONFLICT, "busy"),
            ConsoleError::Control(ControlError::ShuttingDown) => (StatusCode::SERVICE_UNAVAILABLE, "shutting_down"),
            // Converted to `Internal` on the way in.
            ConsoleError::Control(ControlError::ThreadGone) => (StatusCode::SERVICE_UNAVAILABLE, "unavailable"),
            ConsoleError::Unavailable(_) => (StatusCode::SERVICE_UNAVAILABLE, "unavailable"),
            ConsoleError::Storage(_) | ConsoleError::Internal(_) => {
                // Details go to the log (once, here), not to the caller.
                tracing::error!(error = %message, "request failed inside the console");
                return ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "internal",
                    "the console failed to complete the request; see its log",
                );
            }
        };
        ApiError::new(status, code, message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut r = (
            self.status,
            Json(json!({"error": {"code": self.code, "message": self.message}})),
        )
            .into_response();
        if let Some(s) = self.retry_after_s {
            r.headers_mut().insert(axum::http::header::RETRY_AFTER, s.into());
        }
        if self.status == StatusCode::UNAUTHORIZED {
            r.headers_mut()
                .insert("www-authenticate", axum::http::HeaderValue::from_static("Bearer"));
        }
        r
    }
}
