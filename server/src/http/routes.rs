//! REST handlers: parse, call the console, serialise.

use axum::Json;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};

use super::AppState;
use super::error::ApiError;
use super::extract::{Body, Caller, OptionalBody, Params};
use crate::console::{CreateSession, SettingsPatch};
use axum::extract::State;
use ilc_core::kinematics::pose_error;

type ApiResult<T> = Result<T, ApiError>;

/// Runs `f` on a blocking thread at bulk priority (nice 10): slow work
/// never holds a runtime thread, and yields the CPU to the ones answering.
async fn blocking<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> ApiResult<T> {
    tokio::task::spawn_blocking(move || {
        crate::trial::bulk_priority();
        f()
    })
    .await
    .map_err(|_| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "worker failed"))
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
async fn render_slot() -> ApiResult<tokio::sync::SemaphorePermit<'static>> {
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

pub async fn status(State(s): State<AppState>, Caller(p): Caller) -> Json<Value> {
    let c = &s.console;
    Json(json!({
        "caller": p,
        "hardware": c.hardware_status(),
        "control_holder": c.control_holder(),
        "estop_latched": c.estop_latched(),
        "estop_to_hold_ms": c.last_estop_to_hold_ms(),
        "trial_running": c.trial_running(),
        "sessions": c.session_count(),
        "restore_failures": c.restore_failures(),
        "viewers": c.events().subscribers(),
        "version": env!("CARGO_PKG_VERSION"),
    }))
}

pub async fn robot(State(s): State<AppState>, Caller(_): Caller) -> Json<Value> {
    let r = s.console.robot();
    let joints: Vec<Value> = r
        .model
        .joints()
        .iter()
        .zip(r.model.reference())
        .zip(r.model.weights())
        .map(|((j, reference), w)| {
            let finite = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
            json!({"name": j.name, "lower": finite(j.lower), "upper": finite(j.upper), "velocity_limit": j.velocity_limit, "reference": reference, "weight": w})
        })
        .collect();
    Json(json!({
        "config": r.path.display().to_string(),
        "root_link": r.model.root_link(),
        "end_effector_link": r.model.end_effector_link(),
        "joints": joints,
        "ik_tolerance": r.ik.tolerance,
    }))
}

pub async fn tasks(State(s): State<AppState>, Caller(_): Caller) -> Json<Value> {
    let r = s.console.robot();
    let mut out = vec![];
    if let Some(t) = &r.lemniscate {
        out.push(json!({"name": "lemniscate", "description": "writing task: figure eight in the drawing plane", "duration_s": t.duration_s}));
    }
    if let Some(t) = &r.glass {
        out.push(json!({"name": "glass", "description": "glass task: straight fore-aft line, level", "duration_s": t.duration_s}));
    }
    out.push(json!({"name": "custom", "description": "timed poses [t, x, y, z, qx, qy, qz, qw] in `points`"}));
    Json(json!(out))
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TakeControlBody {
    /// Take control from another operator now; needs `reason`.
    #[serde(default)]
    pub force: bool,
    /// Why (journalled and broadcast), at most 500 characters.
    pub reason: Option<String>,
}

pub async fn take_control(
    State(s): State<AppState>,
    Caller(p): Caller,
    OptionalBody(body): OptionalBody<TakeControlBody>,
) -> ApiResult<Json<Value>> {
    if body.reason.as_ref().is_some_and(|r| r.chars().count() > 500) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            "reason: at most 500 characters",
        ));
    }
    let force = body.force.then(|| body.reason.as_deref().unwrap_or(""));
    // Only the lease's small lock; the journal entry is written on a thread of its own.
    let how = s.console.take_control(&p, force)?;
    let taken_from = match how {
        crate::access::Takeover::Free => None,
        crate::access::Takeover::FromIdle { previous } | crate::access::Takeover::Forced { previous, .. } => {
            Some(previous)
        }
    };
    Ok(Json(json!({"control_holder": p.name, "taken_from": taken_from})))
}

/// A single-use ticket for `GET /api/ws?ticket=…`, valid for 30 s.
pub async fn ws_ticket(State(s): State<AppState>, Caller(p): Caller) -> Json<Value> {
    Json(json!({"ticket": s.console.ws_ticket(&p), "expires_in_s": crate::access::TICKET_LIFETIME.as_secs()}))
}

pub async fn release_control(State(s): State<AppState>, Caller(p): Caller) -> ApiResult<Json<Value>> {
    s.console.release_control(&p)?;
    Ok(Json(json!({"control_holder": null})))
}

pub async fn estop(State(s): State<AppState>, Caller(p): Caller) -> Json<Value> {
    s.console.emergency_stop(&p);
    Json(json!({"estop_latched": true, "by": p.name}))
}

pub async fn reset_estop(State(s): State<AppState>, Caller(p): Caller) -> ApiResult<Json<Value>> {
    s.console.reset_emergency_stop(&p)?;
    Ok(Json(json!({"estop_latched": false})))
}

pub async fn list_sessions(State(s): State<AppState>, Caller(_): Caller) -> Json<Value> {
    Json(json!(s.console.sessions()))
}

pub async fn create_session(
    State(s): State<AppState>,
    Caller(p): Caller,
    Body(req): Body<CreateSession>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    let view = blocking(move || c.create_session(&p, req)).await??;
    Ok((StatusCode::CREATED, Json(json!(view))).into_response())
}

pub async fn get_session(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params(id): Params<u64>,
) -> ApiResult<Json<Value>> {
    Ok(Json(json!(s.console.session(id)?)))
}

pub async fn update_settings(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params(id): Params<u64>,
    Body(patch): Body<SettingsPatch>,
) -> ApiResult<Json<Value>> {
    let c = s.console.clone();
    Ok(Json(json!(blocking(move || c.update_settings(&p, id, patch)).await??)))
}

pub async fn plan(State(s): State<AppState>, Caller(p): Caller, Params(id): Params<u64>) -> ApiResult<Json<Value>> {
    let c = s.console.clone();
    Ok(Json(json!(blocking(move || c.plan(&p, id)).await??)))
}

pub async fn pending(State(s): State<AppState>, Caller(_): Caller, Params(id): Params<u64>) -> ApiResult<Json<Value>> {
    Ok(Json(json!(s.console.pending(id)?)))
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApproveBody {
    /// The `plan_id` of the preview the operator reviewed: the hash of the
    /// exact joint command. Missing or stale (another plan is pending): 409.
    pub plan_id: Option<String>,
    /// Learn from the trial even if mocap lost too many samples.
    #[serde(default)]
    pub learn_despite_gaps: bool,
}

pub async fn approve(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params(id): Params<u64>,
    OptionalBody(body): OptionalBody<ApproveBody>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    blocking(move || c.approve(&p, id, body.plan_id.as_deref(), body.learn_despite_gaps)).await??;
    Ok((StatusCode::ACCEPTED, Json(json!({"state": "executing"}))).into_response())
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RejectBody {
    pub reason: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JournalQuery {
    pub session: Option<u64>,
    /// Only entries of this kind (`audit`, `approved`, `emergency_stop`, …).
    pub kind: Option<crate::console::EntryKind>,
    /// At most this many entries (default 1000, at most 10000).
    pub limit: Option<usize>,
}

/// The durable journal: approvals, trials, e-stops, control changes.
pub async fn journal(
    State(s): State<AppState>,
    Caller(_): Caller,
    query: Result<axum::extract::Query<JournalQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Json<Value>> {
    let axum::extract::Query(q) = query.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let limit = q.limit.unwrap_or(1000);
    if !(1..=10_000).contains(&limit) {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid",
            "limit: must be between 1 and 10000",
        ));
    }
    let c = s.console.clone();
    let rows = blocking(move || match q.kind {
        Some(kind) => c.journal_kind(q.session, kind, limit),
        None => c.journal_entries(q.session, limit),
    })
    .await??;
    Ok(Json(json!(rows)))
}

pub async fn restore_failures(State(s): State<AppState>, Caller(_): Caller) -> Json<Value> {
    Json(json!(s.console.restore_failures()))
}

pub async fn reject(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params(id): Params<u64>,
    OptionalBody(body): OptionalBody<RejectBody>,
) -> ApiResult<Json<Value>> {
    let c = s.console.clone();
    Ok(Json(json!(blocking(move || c.reject(&p, id, body.reason)).await??)))
}

pub async fn abort(State(s): State<AppState>, Caller(p): Caller, Params(id): Params<u64>) -> ApiResult<Json<Value>> {
    let c = s.console.clone();
    Ok(Json(json!(blocking(move || c.abort(&p, id)).await??)))
}

pub async fn trials(State(s): State<AppState>, Caller(_): Caller, Params(id): Params<u64>) -> ApiResult<Json<Value>> {
    Ok(Json(json!(s.console.trials(id)?)))
}

pub async fn trial_json(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params((id, trial)): Params<(u64, usize)>,
) -> ApiResult<Json<Value>> {
    let c = s.console.clone();
    let (data, names, reference) = blocking(move || c.trial_data(id, trial)).await??;
    let n = data.times_s.len();
    let reference_rows: Vec<[f64; 7]> = reference[..n.min(reference.len())]
        .iter()
        .map(|p| {
            let t = p.translation.vector;
            let q = p.rotation.coords;
            [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
        })
        .collect();
    Ok(Json(
        json!({"joint_names": names, "reference_poses": reference_rows, "data": data}),
    ))
}

pub async fn trial_csv(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params((id, trial)): Params<(u64, usize)>,
) -> ApiResult<Response> {
    let c = s.console.clone();
    let (data, names, reference) = blocking(move || c.trial_data(id, trial)).await??;
    let mut header: Vec<String> = vec!["t".into()];
    header.extend(names.iter().map(|n| format!("cmd_{n}")));
    header.extend(names.iter().map(|n| format!("meas_{n}")));
    for prefix in ["ref", "act"] {
        header.extend(
            ["x", "y", "z", "qx", "qy", "qz", "qw"]
                .iter()
                .map(|c| format!("{prefix}_{c}")),
        );
    }
    header.extend(
        ["e_x", "e_y", "e_z", "e_rx", "e_ry", "e_rz", "mocap_gap"]
            .iter()
            .map(|s| s.to_string()),
    );
    let mut out = header.join(",");
    out.push('\n');
    // Stored data are checked, not trusted: rows stop at the shortest series.
    let n = data
        .times_s
        .len()
        .min(data.commanded.len())
        .min(data.measured_joints.len())
        .min(reference.len());
    for (j, r) in reference.iter().enumerate().take(n) {
        let mut row: Vec<String> = vec![format!("{:.6}", data.times_s[j])];
        row.extend(data.commanded[j].iter().map(|v| v.to_string()));
        row.extend(data.measured_joints[j].iter().map(|v| v.to_string()));
        let t = r.translation.vector;
        let q = r.rotation.coords;
        row.extend([t.x, t.y, t.z, q.x, q.y, q.z, q.w].iter().map(|v| v.to_string()));
        match data.measured_poses.as_ref().and_then(|p| p.get(j)) {
            Some(&a) => {
                row.extend(a.iter().map(|v| v.to_string()));
                let act = ilc_core::kinematics::pose_from_xyz_quat([a[0], a[1], a[2]], [a[3], a[4], a[5], a[6]])
                    .unwrap_or(*r);
                row.extend(pose_error(r, &act).iter().map(|v| v.to_string()));
                row.push(
                    data.mocap_gap
                        .as_ref()
                        .and_then(|g| g.get(j).copied())
                        .unwrap_or(true)
                        .to_string(),
                );
            }
            None => row.extend(std::iter::repeat_n(String::new(), 13).chain(["true".to_string()])),
        }
        out.push_str(&row.join(","));
        out.push('\n');
    }
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], out).into_response())
}

pub async fn trial_mcap(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params((id, trial)): Params<(u64, usize)>,
) -> ApiResult<Response> {
    let path = s.console.trial_recording(id, trial)?;
    let file = tokio::fs::File::open(&path)
        .await
        .map_err(|_| ApiError::not_found(format!("trial {trial} of session {id} has no recording")))?;
    let name = format!("attachment; filename=\"session-{id}-trial-{trial:03}.mcap\"");
    // Streamed in 64 KiB reads: a long recording is never held in memory.
    let chunks = futures_util::stream::try_unfold(file, |mut file| async move {
        use tokio::io::AsyncReadExt;
        let mut buf = vec![0u8; STREAM_CHUNK];
        let n = file.read(&mut buf).await?;
        buf.truncate(n);
        Ok::<_, std::io::Error>((n > 0).then_some((buf, file)))
    });
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_DISPOSITION, name),
        ],
        axum::body::Body::from_stream(chunks),
    )
        .into_response())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlotQuery {
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub dpi: Option<f32>,
    /// Trial to show against trial 1 (default: the best).
    pub trial: Option<usize>,
}

pub async fn plot_png(
    State(s): State<AppState>,
    Caller(_): Caller,
    Params((id, file)): Params<(u64, String)>,
    query: Result<axum::extract::Query<PlotQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let axum::extract::Query(q) = query.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let name = file
        .strip_suffix(".png")
        .ok_or_else(|| ApiError::not_found("plots are served as <kind>.png"))?;
    let kind = crate::plots::PlotKind::parse(name).ok_or_else(|| {
        ApiError::not_found(format!(
            "no plot `{name}`; kinds: path-xy, path-xz, convergence, errors, joints"
        ))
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
    let png = blocking(move || -> Result<Vec<u8>, crate::console::ConsoleError> {
        let _slot = slot;
        let data = c.plot_data(id, q.trial)?;
        let renderer = c.renderer()?;
        let fig = crate::plots::figure(kind, &data, w, h, dpi);
        let img = renderer
            .render(&fig)
            .map_err(|e| crate::console::ConsoleError::Unavailable(e.to_string()))?;
        Ok(img.to_png(dpi))
    })
    .await??;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

pub async fn report_html(State(s): State<AppState>, Caller(_): Caller, Params(id): Params<u64>) -> ApiResult<Response> {
    let c = s.console.clone();
    let slot = render_slot().await?;
    let built = blocking(move || {
        let _slot = slot;
        crate::report::build(&c, id)
    })
    .await??;
    // The report is self-contained: inline style, embedded images, no script.
    let csp = "default-src 'none'; style-src 'unsafe-inline'; img-src data:; frame-ancestors 'none'";
    Ok((
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CONTENT_SECURITY_POLICY, csp),
        ],
        built.html,
    )
        .into_response())
}

pub async fn bundle_zip(State(s): State<AppState>, Caller(_): Caller, Params(id): Params<u64>) -> ApiResult<Response> {
    let c = s.console.clone();
    let slot = render_slot().await?;
    // The report and its plots are rendered first (a render slot held);
    // the archive, recordings included, is then streamed chunk by chunk.
    let entries = blocking(
        move || -> Result<Vec<crate::report::BundleEntry>, crate::console::ConsoleError> {
            let _slot = slot;
            let built = crate::report::build(&c, id)?;
            let mut entries = vec![crate::report::BundleEntry::bytes(
                "report.html",
                built.html.into_bytes(),
            )];
            entries.extend(built.files);
            Ok(entries)
        },
    )
    .await??;
    let (tx, rx) = tokio::sync::mpsc::channel::<std::io::Result<Vec<u8>>>(STREAM_CHUNKS_QUEUED);
    tokio::task::spawn_blocking(move || {
        crate::trial::bulk_priority();
        let sink = ChannelWriter::new(tx.clone());
        match crate::report::write_zip(&entries, sink).and_then(ChannelWriter::finish) {
            Ok(()) => {}
            // The client went away: nothing to tell anyone.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
            Err(e) => {
                tracing::error!(session = id, error = %e, "bundle stream failed");
                let _ = tx.blocking_send(Err(e));
            }
        }
    });
    let name = format!("attachment; filename=\"session-{id}.zip\"");
    Ok((
        [
            (header::CONTENT_TYPE, "application/zip".to_string()),
            (header::CONTENT_DISPOSITION, name),
        ],
        axum::body::Body::from_stream(receiver_stream(rx)),
    )
        .into_response())
}

/// Chunks a streamed download may have in flight: with 64 KiB chunks a
/// slow client holds at most half a megabyte of it in memory.
const STREAM_CHUNKS_QUEUED: usize = 8;
const STREAM_CHUNK: usize = 64 * 1024;

/// A blocking `Write` that hands 64 KiB chunks to an async response body,
/// waiting while the client is slow; a dropped body is a broken pipe.
struct ChannelWriter {
    tx: tokio::sync::mpsc::Sender<std::io::Result<Vec<u8>>>,
    buf: Vec<u8>,
}

impl ChannelWriter {
    fn new(tx: tokio::sync::mpsc::Sender<std::io::Result<Vec<u8>>>) -> ChannelWriter {
        ChannelWriter {
            tx,
            buf: Vec::with_capacity(STREAM_CHUNK),
        }
    }
    fn send(&mut self) -> std::io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let chunk = std::mem::replace(&mut self.buf, Vec::with_capacity(STREAM_CHUNK));
        self.tx
            .blocking_send(Ok(chunk))
            .map_err(|_| std::io::Error::from(std::io::ErrorKind::BrokenPipe))
    }
    fn finish(mut self) -> std::io::Result<()> {
        self.send()
    }
}

impl std::io::Write for ChannelWriter {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        let room = STREAM_CHUNK - self.buf.len();
        let n = room.min(data.len());
        self.buf.extend_from_slice(&data[..n]);
        if self.buf.len() == STREAM_CHUNK {
            self.send()?;
        }
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn receiver_stream(
    rx: tokio::sync::mpsc::Receiver<std::io::Result<Vec<u8>>>,
) -> impl futures_util::Stream<Item = std::io::Result<Vec<u8>>> {
    futures_util::stream::unfold(rx, |mut rx| async move { rx.recv().await.map(|item| (item, rx)) })
}
