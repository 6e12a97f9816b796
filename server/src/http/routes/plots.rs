//! A session's figures as PNG, rendered on a blocking thread within the render slots.

use super::ApiResult;
use super::SessionPath;
use super::{blocking, render_slot};
use crate::http::AppState;
use crate::http::error::ApiError;
use crate::http::extract::{Caller, Params};
use crate::http::responses::{
    Binary, Conflict, Malformed, NoSuchSession, OutOfBounds, RenderUnavailable, Unauthorized,
};
use crate::ids::SessionId;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct PlotQuery {
    /// Pixels (default 1200).
    #[param(minimum = 64, maximum = 4096)]
    pub width: Option<u32>,
    /// Pixels (default 800).
    #[param(minimum = 64, maximum = 4096)]
    pub height: Option<u32>,
    /// Text and line scale (default 96).
    #[param(minimum = 48, maximum = 600)]
    pub dpi: Option<f32>,
    /// Trial to show against trial 1 (default: the best).
    #[param(minimum = 1, maximum = 1000)]
    pub trial: Option<usize>,
}

/// The `{file}` of the plot route, for the document: one name per
/// [`PlotKind`](crate::plots::PlotKind), so the list cannot drift.
pub struct PlotFile;

impl utoipa::PartialSchema for PlotFile {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ObjectBuilder, Type};
        ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some(crate::plots::PlotKind::ALL.map(|k| format!("{}.png", k.name()))))
            .into()
    }
}

impl utoipa::ToSchema for PlotFile {}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/plots/{file}", operation_id = "render_session_plot", tag = "plots",
    summary = "A plot",
    params(SessionPath, ("file" = PlotFile, Path, description = "the plot"), PlotQuery),
    responses(
        (status = 200, description = "the plot, rendered on the GPU (or llvmpipe)", content((Binary = "image/png"), (Binary = "application/octet-stream"))),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        OutOfBounds,
        RenderUnavailable
    )
)]
pub async fn plot_png(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params((id, file)): Params<(SessionId, String)>,
    query: Result<axum::extract::Query<PlotQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let axum::extract::Query(q) = query.map_err(|e| ApiError::bad_request(e.body_text()))?;
    // An unknown plot is a resource that does not exist: 404, naming the kinds.
    let kind = file
        .strip_suffix(".png")
        .and_then(crate::plots::PlotKind::parse)
        .ok_or_else(|| {
            let names: Vec<String> = crate::plots::PlotKind::ALL
                .iter()
                .map(|k| format!("{}.png", k.name()))
                .collect();
            ApiError::not_found(format!("no plot `{file}`; plots: {}", names.join(", ")))
        })?;
    let (w, h, dpi) = (q.width.unwrap_or(1200), q.height.unwrap_or(800), q.dpi.unwrap_or(96.0));
    if !(64..=4096).contains(&w) || !(64..=4096).contains(&h) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            "width and height must be between 64 and 4096 px",
        ));
    }
    if !(48.0..=600.0).contains(&dpi) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            "dpi must be between 48 and 600",
        ));
    }
    let c = s.console.clone();
    let slot = render_slot().await?;
    let png = blocking(move || -> Result<Vec<u8>, crate::error::ConsoleError> {
        let _slot = slot;
        let data = c.sessions.plot_data(id, q.trial)?;
        c.renderer.png(&crate::plots::figure(kind, &data, w, h, dpi))
    })
    .await??;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}
