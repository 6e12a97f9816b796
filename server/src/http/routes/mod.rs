//! The REST routes, one file per resource. Each handler parses its
//! request (typed extractors), calls the console off the runtime where the
//! work is slow, and serialises the answer; errors leave as [`ApiError`].

pub mod access;
pub mod compare;
pub mod control;
pub mod journal;
pub mod models;
pub mod plots;
pub mod registration;
pub mod reports;
pub mod sessions;
pub mod status;
pub mod sweeps;
pub mod trial_data;
pub mod trials;

use crate::http::error::ApiError;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

pub(crate) type ApiResult<T> = Result<T, ApiError>;

/// Runs `f` on a blocking thread at bulk priority (nice 10): slow work
/// never holds a runtime thread, and yields the CPU to the ones answering.
pub(super) async fn blocking<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> ApiResult<T> {
    tokio::task::spawn_blocking(move || {
        crate::control::bulk_priority();
        f()
    })
    .await
    .map_err(|_| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "worker failed"))
}

/// Session ids the API documents (and the journal filter checks).
pub const MAX_SESSION_ID: u64 = i32::MAX as u64;

/// The path of a route on one session, declared once for all of them
/// (`params(SessionPath)`); the handler parses it with `Params<SessionId>`.
#[derive(utoipa::IntoParams)]
#[into_params(parameter_in = Path)]
#[allow(dead_code)] // Documentation only.
pub struct SessionPath {
    /// session id
    #[param(minimum = 0, maximum = 2147483647)]
    id: u64,
}

/// The path of a route on one trial of a session.
#[derive(utoipa::IntoParams)]
#[into_params(parameter_in = Path)]
#[allow(dead_code)] // Documentation only.
pub struct TrialPath {
    /// session id
    #[param(minimum = 0, maximum = 2147483647)]
    id: u64,
    /// trial number
    #[param(minimum = 1, maximum = 1000)]
    trial: usize,
}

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

/// Reasons (for a forced takeover, a rejection) are journalled and shown:
/// at most this many characters.
pub const MAX_REASON_CHARS: usize = 500;

pub(super) fn check_reason(reason: Option<&str>) -> ApiResult<()> {
    if reason.is_some_and(|r| r.chars().count() > MAX_REASON_CHARS) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            format!("reason: at most {MAX_REASON_CHARS} characters"),
        ));
    }
    Ok(())
}
