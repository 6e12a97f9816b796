//! `GET /api/compare…`: sessions side by side, as JSON, a plot and a report
//! section.

use super::ApiResult;
use super::{MAX_SESSION_ID, blocking, render_slot, report_page};
use crate::error::ConsoleError;
use crate::http::AppState;
use crate::http::bodies::ErrorBody;
use crate::http::error::ApiError;
use crate::http::extract::Caller;
use crate::http::responses::{Binary, RenderUnavailable, Unauthorized};
use crate::ids::SessionId;
use crate::session::{Comparison, DEFAULT_TARGET_E_NORM, MAX_COMPARED};
use axum::Json;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct CompareQuery {
    /// Session ids, comma-separated: 2 to 8 distinct ones, e.g. `1,2`.
    #[param(
        value_type = std::collections::BTreeSet<u64>,
        min_items = 2,
        max_items = 8,
        maximum = 2147483647,
        style = Form,
        explode = false,
        example = json!([1, 2])
    )]
    pub sessions: String,
    /// e_norm that counts as reached (default 1e-4), in (0, 1].
    #[param(exclusive_minimum = 0.0, maximum = 1.0)]
    pub target: Option<f64>,
}

impl CompareQuery {
    /// The ids and the target, or a 400 naming the field.
    fn parse(&self) -> ApiResult<(Vec<SessionId>, f64)> {
        let mut ids = Vec::new();
        for part in self.sessions.split(',') {
            let id = part
                .trim()
                .parse::<u64>()
                .ok()
                .filter(|id| *id <= MAX_SESSION_ID)
                .map(SessionId)
                .ok_or_else(|| {
                    ApiError::bad_request(format!(
                        "sessions: `{part}` is not a session id (0 to {MAX_SESSION_ID})"
                    ))
                })?;
            if ids.contains(&id) {
                return Err(ApiError::bad_request(format!("sessions: {id} is listed twice")));
            }
            ids.push(id);
            if ids.len() > MAX_COMPARED {
                return Err(ApiError::bad_request(format!(
                    "sessions: at most {MAX_COMPARED} sessions are compared at once"
                )));
            }
        }
        if ids.len() < 2 {
            return Err(ApiError::bad_request("sessions: name at least 2 sessions, e.g. `1,2`"));
        }
        let target = self.target.unwrap_or(DEFAULT_TARGET_E_NORM);
        if !(target.is_finite() && target > 0.0 && target <= 1.0) {
            return Err(ApiError::bad_request(format!(
                "target: {target} is not an e_norm in (0, 1]"
            )));
        }
        Ok((ids, target))
    }
}

type QueryResult = Result<axum::extract::Query<CompareQuery>, axum::extract::rejection::QueryRejection>;

fn parsed(query: QueryResult) -> ApiResult<(Vec<SessionId>, f64)> {
    let axum::extract::Query(q) = query.map_err(|e| ApiError::bad_request(e.body_text()))?;
    q.parse()
}

#[utoipa::path(
    get,
    path = "/api/compare", operation_id = "compare_sessions", tag = "compare",
    summary = "Sessions side by side: convergence, trials to target, final errors",
    params(CompareQuery),
    responses(
        (status = 200, description = "the sessions in the order named", body = Comparison),
        (status = 400, description = "malformed query; the message names the field", body = ErrorBody),
        Unauthorized,
        (status = 404, description = "no such session", body = ErrorBody)
    )
)]
pub async fn compare(State(s): State<AppState>, Caller(_): Caller, query: QueryResult) -> ApiResult<Json<Comparison>> {
    let (ids, target) = parsed(query)?;
    let c = s.console.clone();
    Ok(Json(blocking(move || c.compare(&ids, target)).await??))
}

fn render(c: &crate::console::Console, comparison: &Comparison) -> Result<Vec<u8>, ConsoleError> {
    c.renderer
        .png(&crate::report::comparison_figure(comparison, 1100, 620, 96.0))
}

#[utoipa::path(
    get,
    path = "/api/compare/convergence.png", operation_id = "render_comparison_plot", tag = "compare",
    summary = "The compared sessions' convergence on one log axis",
    params(CompareQuery),
    responses(
        (status = 200, description = "1100×620 px, rendered on the GPU (or llvmpipe)", content((Binary = "image/png"), (Binary = "application/octet-stream"))),
        (status = 400, description = "malformed query; the message names the field", body = ErrorBody),
        Unauthorized,
        (status = 404, description = "no such session", body = ErrorBody),
        RenderUnavailable
    )
)]
pub async fn convergence_png(State(s): State<AppState>, Caller(_): Caller, query: QueryResult) -> ApiResult<Response> {
    let (ids, target) = parsed(query)?;
    let c = s.console.clone();
    let slot = render_slot().await?;
    let png = blocking(move || {
        let _slot = slot;
        render(&c, &c.compare(&ids, target)?)
    })
    .await??;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

#[utoipa::path(
    get,
    path = "/api/compare/report.html", operation_id = "get_comparison_report", tag = "compare",
    summary = "The comparison as a report section (a self-contained page)",
    params(CompareQuery),
    responses(
        (status = 200, description = "the overlay and the table; its `<section id=\"comparison\">` fits into a session report", body = String, content_type = "text/html"),
        (status = 400, description = "malformed query; the message names the field", body = ErrorBody),
        Unauthorized,
        (status = 404, description = "no such session", body = ErrorBody),
        RenderUnavailable
    )
)]
pub async fn report_html(State(s): State<AppState>, Caller(_): Caller, query: QueryResult) -> ApiResult<Response> {
    let (ids, target) = parsed(query)?;
    let c = s.console.clone();
    let slot = render_slot().await?;
    let html = blocking(move || -> Result<String, ConsoleError> {
        let _slot = slot;
        let comparison = c.compare(&ids, target)?;
        Ok(crate::report::compare::page(&comparison, &render(&c, &comparison)?))
    })
    .await??;
    Ok(report_page(html))
}
