//! `GET /api/journal`: the journal, paged.

use super::ApiResult;
use super::{MAX_SESSION_ID, blocking};
use crate::http::AppState;
use crate::http::error::ApiError;
use crate::http::extract::Caller;
use crate::http::responses::{Malformed, OutOfBounds, Unauthorized};
use crate::journal::JournalRow;
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::Deserialize;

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
    )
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
    let rows = blocking(move || c.sessions.journal_page(q.session, q.kind, page)).await??;
    Ok(Json(rows))
}
