//! One MCAP file per executed trial: JSON messages, zstd chunks, indexed.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use ilc_core::ilc::TrialMetrics;
use ilc_core::kinematics::Pose;
use ilc_core::nalgebra::Vector6;
use mcap::records::MessageHeader;
use serde_json::{Value, json};

/// Everything a trial's recording holds, on the command timeline.
pub struct TrialRecording<'a> {
    pub session_id: u64,
    pub trial: usize,
    /// Wall-clock start of the trial (ns since the Unix epoch).
    pub start_unix_ns: u64,
    pub times_s: &'a [f64],
    pub joint_names: &'a [String],
    pub reference: &'a [Pose],
    pub desired: &'a [Pose],
    pub measured: Option<&'a [Pose]>,
    pub gap: Option<&'a [bool]>,
    pub commanded: &'a [Vec<f64>],
    pub measured_joints: &'a [Vec<f64>],
    pub errors: Option<&'a [Vector6<f64>]>,
    pub filtered_errors: Option<&'a [Vector6<f64>]>,
    pub metrics: Option<TrialMetrics>,
    pub outcome: &'a str,
}

const TIME: &str =
    r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0}}}"#;
const VEC3: &str =
    r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUAT: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;

fn pose_in_frame_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PoseInFrame","description":"A timestamped pose for an object or reference frame in 3D space","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{{"type":"object","properties":{{"position":{VEC3},"orientation":{QUAT}}}}}}}}}"#
    )
}

fn frame_transform_schema() -> String {
    format!(
        r#"{{"title":"foxglove.FrameTransform","description":"A transform between two reference frames in 3D space","type":"object","properties":{{"timestamp":{TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{VEC3},"rotation":{QUAT}}}}}"#
    )
}

fn joints_schema() -> String {
    format!(
        r#"{{"title":"ilc.JointPositions","description":"Controlled joint positions in config order (rad or m)","type":"object","properties":{{"timestamp":{TIME},"sample":{{"type":"integer"}},"names":{{"type":"array","items":{{"type":"string"}}}},"positions":{{"type":"array","items":{{"type":"number"}}}}}}}}"#
    )
}

fn error_schema() -> String {
    format!(
        r#"{{"title":"ilc.PoseError","description":"Tracking error X_ref - X_act in the base frame: position (m) and rotation vector (rad)","type":"object","properties":{{"timestamp":{TIME},"sample":{{"type":"integer"}},"position_m":{VEC3},"rotation_rad":{VEC3},"mocap_gap":{{"type":"boolean"}}}}}}"#
    )
}

fn metrics_schema() -> &'static str {
    r#"{"title":"ilc.TrialMetrics","description":"Per-trial metrics (eq. 5 of Bhounsule and Yamane)","type":"object","properties":{"session_id":{"type":"integer"},"trial":{"type":"integer"},"outcome":{"type":"string"},"e_norm":{"type":["number","null"]},"max_position_error_m":{"type":["number","null"]},"max_orientation_error_rad":{"type":["number","null"]},"samples":{"type":"integer"}}}"#
}

fn stamp(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn pose_json(p: &Pose) -> Value {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    json!({"position": {"x": t.x, "y": t.y, "z": t.z}, "orientation": {"x": q.x, "y": q.y, "z": q.z, "w": q.w}})
}

fn error_json(ns: u64, j: usize, e: &Vector6<f64>, gap: bool) -> Value {
    json!({"timestamp": stamp(ns), "sample": j, "position_m": {"x": e[0], "y": e[1], "z": e[2]}, "rotation_rad": {"x": e[3], "y": e[4], "z": e[5]}, "mocap_gap": gap})
}

/// Writes the trial to `path` (zstd-compressed chunks, with summary indexes).
pub fn write_trial_mcap(path: &Path, r: &TrialRecording<'_>) -> mcap::McapResult<()> {
    let file = BufWriter::new(File::create(path)?);
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library("ilc-console")
        .create(file)?;
    let meta = BTreeMap::new();
    let pose_schema = w.add_schema("foxglove.PoseInFrame", "jsonschema", pose_in_frame_schema().as_bytes())?;
    let tf_schema = w.add_schema(
        "foxglove.FrameTransform",
        "jsonschema",
        frame_transform_schema().as_bytes(),
    )?;
    let joints_schema = w.add_schema("ilc.JointPositions", "jsonschema", joints_schema().as_bytes())?;
    let error_schema = w.add_schema("ilc.PoseError", "jsonschema", error_schema().as_bytes())?;
    let metrics_schema = w.add_schema("ilc.TrialMetrics", "jsonschema", metrics_schema().as_bytes())?;
    let reference = w.add_channel(pose_schema, "/tool/reference", "json", &meta)?;
    let desired = w.add_channel(pose_schema, "/tool/desired", "json", &meta)?;
    let measured = w.add_channel(pose_schema, "/tool/measured", "json", &meta)?;
    let tf = w.add_channel(tf_schema, "/tf", "json", &meta)?;
    let commanded = w.add_channel(joints_schema, "/joints/commanded", "json", &meta)?;
    let measured_joints = w.add_channel(joints_schema, "/joints/measured", "json", &meta)?;
    let raw = w.add_channel(error_schema, "/error/raw", "json", &meta)?;
    let filtered = w.add_channel(error_schema, "/error/filtered", "json", &meta)?;
    let metrics = w.add_channel(metrics_schema, "/trial/metrics", "json", &meta)?;

    let mut seq = 0u32;
    let mut put = |w: &mut mcap::Writer<BufWriter<File>>, channel: u16, ns: u64, v: &Value| -> mcap::McapResult<()> {
        seq += 1;
        let header = MessageHeader {
            channel_id: channel,
            sequence: seq,
            log_time: ns,
            publish_time: ns,
        };
        w.write_to_known_channel(&header, v.to_string().as_bytes())
    };
    for (j, &t) in r.times_s.iter().enumerate() {
        let ns = r.start_unix_ns + (t.max(0.0) * 1e9) as u64;
        let frame = |p: &Pose| json!({"timestamp": stamp(ns), "frame_id": "base", "pose": pose_json(p)});
        put(&mut w, reference, ns, &frame(&r.reference[j]))?;
        put(&mut w, desired, ns, &frame(&r.desired[j]))?;
        let gap = r.gap.map(|g| g[j]).unwrap_or(true);
        if let Some(m) = r.measured {
            if !gap {
                put(&mut w, measured, ns, &frame(&m[j]))?;
                let p = pose_json(&m[j]);
                put(
                    &mut w,
                    tf,
                    ns,
                    &json!({"timestamp": stamp(ns), "parent_frame_id": "base", "child_frame_id": "tool_measured", "translation": p["position"], "rotation": p["orientation"]}),
                )?;
            }
        }
        put(
            &mut w,
            commanded,
            ns,
            &json!({"timestamp": stamp(ns), "sample": j, "names": r.joint_names, "positions": r.commanded[j]}),
        )?;
        put(
            &mut w,
            measured_joints,
            ns,
            &json!({"timestamp": stamp(ns), "sample": j, "names": r.joint_names, "positions": r.measured_joints[j]}),
        )?;
        if let Some(e) = r.errors {
            put(&mut w, raw, ns, &error_json(ns, j, &e[j], gap))?;
        }
        if let Some(e) = r.filtered_errors {
            put(&mut w, filtered, ns, &error_json(ns, j, &e[j], gap))?;
        }
    }
    let end = r.start_unix_ns + (r.times_s.last().copied().unwrap_or(0.0).max(0.0) * 1e9) as u64;
    put(
        &mut w,
        metrics,
        end,
        &json!({
            "session_id": r.session_id, "trial": r.trial, "outcome": r.outcome,
            "e_norm": r.metrics.map(|m| m.e_norm),
            "max_position_error_m": r.metrics.map(|m| m.max_position_error_m),
            "max_orientation_error_rad": r.metrics.map(|m| m.max_orientation_error_rad),
            "samples": r.times_s.len(),
        }),
    )?;
    w.finish()?;
    Ok(())
}
