//! One trial's data: its JSON, `data.csv` and `recording.mcap`, streamed within the download bounds.

use super::ApiResult;
use super::TrialPath;
use super::blocking;
use crate::http::AppState;
use crate::http::bodies::TrialBody;
use crate::http::downloads::{DOWNLOADS, stream};
use crate::http::error::ApiError;
use crate::http::extract::{Caller, Params};
use crate::http::responses::{
    Binary, Conflict, DownloadsBusy, Malformed, NoSuchSession, TooManyDownloads, Unauthorized,
};
use crate::ids::SessionId;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use ilc_core::kinematics::pose_error;

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/trials/{trial}", operation_id = "get_trial", tag = "trials",
    summary = "A trial's data",
    params(TrialPath),
    responses(
        (status = 200, description = "one trial's recorded data", body = TrialBody),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        TooManyDownloads, DownloadsBusy
    )
)]
pub async fn trial_json(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params((id, trial)): Params<(SessionId, usize)>,
) -> ApiResult<Response> {
    let slot = DOWNLOADS.take(&p)?;
    let c = s.console.clone();
    let (data, names, reference) = blocking(move || c.sessions.trial_data(id, trial)).await??;
    // Serialised on the download's own thread, streamed as it is written.
    let body = stream(slot, "trial.json", move |out| {
        let n = data.times_s.len();
        let reference_poses = reference[..n.min(reference.len())]
            .iter()
            .map(|p| {
                let t = p.translation.vector;
                let q = p.rotation.coords;
                [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
            })
            .collect();
        let body = TrialBody {
            joint_names: names,
            reference_poses,
            data,
        };
        serde_json::to_writer(out, &body).map_err(std::io::Error::other)
    });
    Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/trials/{trial}/data.csv", operation_id = "download_trial_csv", tag = "trials",
    summary = "A trial as CSV",
    params(TrialPath),
    responses(
        (status = 200, description = "the trial as CSV, one row per sample", body = String, content_type = "text/csv"),
        Malformed,
        Unauthorized,
        NoSuchSession,
        Conflict,
        TooManyDownloads, DownloadsBusy
    )
)]
pub async fn trial_csv(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params((id, trial)): Params<(SessionId, usize)>,
) -> ApiResult<Response> {
    let slot = DOWNLOADS.take(&p)?;
    let c = s.console.clone();
    let (data, names, reference) = blocking(move || c.sessions.trial_data(id, trial)).await??;
    let body = stream(slot, "data.csv", move |out| write_csv(out, &data, &names, &reference));
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], body).into_response())
}

/// A trial as CSV, one row per sample, written as it goes.
fn write_csv(
    out: &mut impl std::io::Write,
    data: &crate::recording::TrialData,
    names: &[String],
    reference: &[ilc_core::kinematics::Pose],
) -> std::io::Result<()> {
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
    writeln!(out, "{}", header.join(","))?;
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
        writeln!(out, "{}", row.join(","))?;
    }
    Ok(())
}

#[utoipa::path(
    get,
    path = "/api/sessions/{id}/trials/{trial}/recording.mcap", operation_id = "download_trial_recording", tag = "trials",
    summary = "A trial's recording",
    params(TrialPath),
    responses(
        (status = 200, description = "the trial's MCAP recording, streamed", body = inline(Binary), content_type = "application/octet-stream"),
        Malformed,
        Unauthorized,
        NoSuchSession,
        TooManyDownloads,
        DownloadsBusy
    )
)]
pub async fn trial_mcap(
    State(s): State<AppState>,
    Caller(p): Caller,
    Params((id, trial)): Params<(SessionId, usize)>,
) -> ApiResult<Response> {
    let slot = DOWNLOADS.take(&p)?;
    let path = s.console.sessions.trial_recording(id, trial)?;
    let file = blocking(move || std::fs::File::open(&path))
        .await?
        .map_err(|_| ApiError::not_found(format!("trial {trial} of session {id} has no recording")))?;
    let name = format!("attachment; filename=\"session-{id}-trial-{trial:03}.mcap\"");
    // Streamed in chunks like every download: a long recording is never
    // held in memory, and a client that stops reading is dropped.
    let body = stream(slot, "recording.mcap", move |out| {
        let mut file = file;
        std::io::copy(&mut file, out).map(|_| ())
    });
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_DISPOSITION, name),
        ],
        body,
    )
        .into_response())
}
