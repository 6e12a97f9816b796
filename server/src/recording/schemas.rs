//! JSON schemas of the recorded messages (Foxglove's where one exists) and
//! their encoders.

use ilc_core::kinematics::{LinkTree, Pose};
use ilc_core::nalgebra::Vector6;
use serde_json::{Value, json};

const TIME: &str =
    r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0}}}"#;
const VEC3: &str =
    r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUAT: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;

pub fn pose_in_frame() -> String {
    format!(
        r#"{{"title":"foxglove.PoseInFrame","description":"A timestamped pose for an object or reference frame in 3D space","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{{"type":"object","properties":{{"position":{VEC3},"orientation":{QUAT}}}}}}}}}"#
    )
}

pub fn frame_transform() -> String {
    format!(
        r#"{{"title":"foxglove.FrameTransform","description":"A transform between two reference frames in 3D space","type":"object","properties":{{"timestamp":{TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{VEC3},"rotation":{QUAT}}}}}"#
    )
}

pub fn frame_transforms() -> String {
    format!(
        r#"{{"title":"foxglove.FrameTransforms","description":"An array of FrameTransform messages","type":"object","properties":{{"transforms":{{"type":"array","items":{}}}}}}}"#,
        frame_transform()
    )
}

pub fn string() -> &'static str {
    r#"{"title":"std_msgs/String","type":"object","properties":{"data":{"type":"string"}}}"#
}

pub fn joints() -> String {
    format!(
        r#"{{"title":"ilc.JointPositions","description":"Controlled joint positions in config order (rad or m)","type":"object","properties":{{"timestamp":{TIME},"sample":{{"type":"integer"}},"names":{{"type":"array","items":{{"type":"string"}}}},"positions":{{"type":"array","items":{{"type":"number"}}}}}}}}"#
    )
}

pub fn pose_error() -> String {
    format!(
        r#"{{"title":"ilc.PoseError","description":"Tracking error X_ref - X_act in the base frame: position (m) and rotation vector (rad)","type":"object","properties":{{"timestamp":{TIME},"sample":{{"type":"integer"}},"position_m":{VEC3},"rotation_rad":{VEC3},"mocap_gap":{{"type":"boolean"}}}}}}"#
    )
}

pub fn log() -> String {
    format!(
        r#"{{"title":"foxglove.Log","description":"A log message","type":"object","properties":{{"timestamp":{TIME},"level":{{"type":"integer","minimum":0,"maximum":5,"description":"0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"}},"message":{{"type":"string"}},"name":{{"type":"string"}},"file":{{"type":"string"}},"line":{{"type":"integer","minimum":0}}}}}}"#
    )
}

pub fn metrics() -> &'static str {
    r#"{"title":"ilc.TrialMetrics","description":"Per-trial metrics (eq. 5 of Bhounsule and Yamane)","type":"object","properties":{"session_id":{"type":"integer"},"trial":{"type":"integer"},"outcome":{"type":"string"},"e_norm":{"type":["number","null"]},"max_position_error_m":{"type":["number","null"]},"max_orientation_error_rad":{"type":["number","null"]},"samples":{"type":"integer"}}}"#
}

pub fn mocap_frame() -> String {
    format!(
        r#"{{"title":"ilc.MocapFrame","description":"One raw motion-capture frame as it arrived during the trial: its capture instant (timestamp, and on the console's clock), when the control thread received it, and the tool pose in the base frame, or null when the tool was not tracked (or the frame jumped farther than the joints allow)","type":"object","properties":{{"timestamp":{TIME},"sample":{{"type":"integer"}},"capture_time_s":{{"type":"number"}},"received_time_s":{{"type":"number"}},"tracked":{{"type":"boolean"}},"pose":{{"type":["object","null"],"properties":{{"position":{VEC3},"orientation":{QUAT}}}}}}}}}"#
    )
}

pub fn stamp(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

pub fn pose_json(p: &Pose) -> Value {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    json!({"position": {"x": t.x, "y": t.y, "z": t.z}, "orientation": {"x": q.x, "y": q.y, "z": q.z, "w": q.w}})
}

/// A `foxglove.PoseInFrame` in the base frame.
pub fn frame(ns: u64, p: &Pose) -> Value {
    json!({"timestamp": stamp(ns), "frame_id": "base", "pose": pose_json(p)})
}

/// An `ilc.PoseError` of sample `j`.
pub fn error_json(ns: u64, j: usize, e: &Vector6<f64>, gap: bool) -> Value {
    json!({"timestamp": stamp(ns), "sample": j, "position_m": {"x": e[0], "y": e[1], "z": e[2]}, "rotation_rad": {"x": e[3], "y": e[4], "z": e[5]}, "mocap_gap": gap})
}

/// An `ilc.JointPositions` of sample `j` (with the state's arrival time, measured joints).
pub fn joints_json(ns: u64, j: usize, time_s: Option<f64>, names: &[String], positions: &[f64]) -> Value {
    let mut v = json!({"timestamp": stamp(ns), "sample": j, "names": names, "positions": positions});
    if let Some(t) = time_s {
        v["time_s"] = json!(t);
    }
    v
}

/// One `foxglove.FrameTransforms`: parent → child for every URDF joint, and
/// `base` → the URDF root so the links sit in the frame the tool poses use.
pub fn link_transforms(tree: &LinkTree, ns: u64, q: &[f64]) -> Value {
    let transform = |parent: &str, child: &str, p: &Pose| {
        let p = pose_json(p);
        json!({"timestamp": stamp(ns), "parent_frame_id": parent, "child_frame_id": child, "translation": p["position"], "rotation": p["orientation"]})
    };
    let mut transforms = Vec::with_capacity(tree.joints.len() + 1);
    if tree.root != "base" {
        transforms.push(transform("base", &tree.root, &Pose::identity()));
    }
    for (j, t) in tree.joints.iter().zip(tree.transforms(q)) {
        transforms.push(transform(&j.parent, &j.child, &t));
    }
    json!({ "transforms": transforms })
}
