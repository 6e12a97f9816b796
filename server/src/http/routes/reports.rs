//! A session's HTML report and its ZIP bundle.

use super::ApiResult;
use super::SessionPath;
use super::{blocking, render_slot, report_page};
use crate::http::AppState;
use crate::http::downloads::{DOWNLOADS, stream};
use crate::http::extract::{Caller, Params};
use crate::http::responses::{
    Binary, Conflict, Malformed, NoSuchSession, RenderUnavailable, TooManyDownloads, Unauthorized,
};
use crate::ids::SessionId;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/report.html", operation_id = "get_session_report", tag = "reports",
    summary = "The session report",
    params(SessionPath),
    responses(
        (status = 200, description = "a self-contained HTML report", body = String, content_type = "text/html"),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        RenderUnavailable
    )
)]
pub async fn report_html(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<SessionId>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    let slot = render_slot().await?;
    let built = blocking(move || {
        let _slot = slot;
        c.report(id)
    })
    .await??;
    Ok(report_page(built.html))
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/bundle.zip", operation_id = "download_session_bundle", tag = "reports",
    summary = "The session bundle",
    params(SessionPath),
    responses(
        (status = 200, description = "report, summary, learned command and recordings as a streamed ZIP (ZIP64 past 4 GiB)", content((Binary = "application/zip"), (Binary = "application/octet-stream"))),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        RenderUnavailable,
        TooManyDownloads
    )
)]
pub async fn bundle_zip(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params(id): Params<SessionId>,
) -> ApiResult<Response> {
    let download = DOWNLOADS.take(&p)?;
    let c = s.console.clone();
    let slot = render_slot().await?;
    // The report and its plots are rendered first (a render slot held);
    // the archive, recordings included, is then streamed chunk by chunk.
    let entries = blocking(
        move || -> Result<Vec<crate::report::BundleEntry>, crate::error::ConsoleError> {
            let _slot = slot;
            let built = c.report(id)?;
            let mut entries = vec![crate::report::BundleEntry::bytes(
                "report.html",
                built.html.into_bytes(),
            )];
            entries.extend(built.files);
            Ok(entries)
        },
    )
    .await??;
    let body = stream(download, "bundle.zip", move |out| {
        crate::report::write_zip(&entries, out).map(|_| ())
    });
    let name = format!("attachment; filename=\"session-{id}.zip\"");
    Ok((
        [
            (header::CONTENT_TYPE, "application/zip".to_string()),
            (header::CONTENT_DISPOSITION, name),
        ],
        body,
    )
        .into_response())
}
