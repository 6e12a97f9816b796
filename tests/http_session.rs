//! Whole sessions over real sockets: REST to convergence with a WebSocket
//! viewer, approval gating, e-stop mid-trial, recordings, restart.

use crate::common;

use std::time::Duration;

use common::server::*;
use futures_util::StreamExt;
use ilc_console::clock::Pacing;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

struct Api {
    base: String,
    http: reqwest::Client,
}

impl Api {
    async fn call(&self, method: &str, path: &str, token: &str, body: Option<Value>) -> (u16, Value) {
        let url = format!("{}{path}", self.base);
        let mut req = self.http.request(method.parse().unwrap(), &url).bearer_auth(token);
        if let Some(b) = body {
            req = req.json(&b);
        }
        let resp = req.send().await.unwrap();
        let status = resp.status().as_u16();
        let bytes = resp.bytes().await.unwrap();
        (status, serde_json::from_slice(&bytes).unwrap_or(Value::Null))
    }
    async fn bytes(&self, path: &str, token: &str) -> (u16, Vec<u8>) {
        let resp = self
            .http
            .get(format!("{}{path}", self.base))
            .bearer_auth(token)
            .send()
            .await
            .unwrap();
        (resp.status().as_u16(), resp.bytes().await.unwrap().to_vec())
    }
}

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn viewer(base: &str, token: &str) -> Ws {
    let url = format!("{}/api/ws?token={token}", base.replace("http://", "ws://"));
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    let hello = next_event(&mut ws).await;
    assert_eq!(hello["type"], "hello");
    ws
}

async fn next_event(ws: &mut Ws) -> Value {
    loop {
        let msg = tokio::time::timeout(Duration::from_secs(60), ws.next())
            .await
            .expect("event within 60 s")
            .unwrap()
            .unwrap();
        if let Message::Text(t) = msg {
            return serde_json::from_str(&t).unwrap();
        }
    }
}

/// Events until one of type `kind` arrives; returns them all.
async fn until(ws: &mut Ws, kind: &str) -> Vec<Value> {
    let mut seen = Vec::new();
    loop {
        let e = next_event(ws).await;
        let done = e["type"] == kind;
        seen.push(e);
        if done {
            return seen;
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_learns_to_convergence_through_the_api_and_survives_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let api = Api {
        base: spawn(console.clone()).await,
        http: reqwest::Client::new(),
    };
    let mut ws = viewer(&api.base, VIEWER).await;

    assert_eq!(api.call("POST", "/api/control/take", OPERATOR, None).await.0, 200);
    let (s, session) = api
        .call(
            "POST",
            "/api/sessions",
            OPERATOR,
            Some(json!({"task": "glass", "law": "secant", "patience": 2, "max_trials": 12})),
        )
        .await;
    assert_eq!(s, 201, "{session}");
    let id = session["id"].as_u64().unwrap();

    // Planning alone moves nothing: the command waits for approval.
    let (s, preview) = api
        .call("POST", &format!("/api/sessions/{id}/plan"), OPERATOR, None)
        .await;
    assert_eq!(s, 200, "{preview}");
    assert_eq!(preview["trial"], 1);
    assert_eq!(preview["samples"], 721);
    assert!(preview["predicted_path"].as_array().unwrap().len() > 100);
    assert_eq!(preview["joint_names"].as_array().unwrap().len(), 15);
    assert!(preview["ik_failures"].as_array().unwrap().is_empty());
    // Before any trial the dynamics are unknown, and the preview says why.
    let c = &preview["convergence"];
    assert_eq!(c["verdict"], "unknown", "{c}");
    assert_eq!(c["reason"], "too_few_trials (x)", "{c}");
    assert!(
        c["worst_factor"].is_null() && c["factor"].as_array().unwrap().is_empty(),
        "{c}"
    );
    // "Near a limit" is one rule: /api/robot's margin, applied by the preview.
    let (_, robot) = api.call("GET", "/api/robot", VIEWER, None).await;
    for (k, j) in robot["joints"].as_array().unwrap().iter().enumerate() {
        let range = j["upper"].as_f64().unwrap() - j["lower"].as_f64().unwrap();
        let margin = j["near_limit_margin"].as_f64().unwrap();
        assert!((margin - (0.05 * range).max(0.05)).abs() < 1e-12, "{j}");
        let closest = preview["limit_margin_lower"][k]
            .as_f64()
            .unwrap()
            .min(preview["limit_margin_upper"][k].as_f64().unwrap());
        assert_eq!(preview["near_limit"][k].as_bool(), Some(closest < margin), "{j}");
    }
    let (_, pending) = api
        .call("GET", &format!("/api/sessions/{id}/pending"), VIEWER, None)
        .await;
    assert_eq!(pending["trial"], 1);
    let (_, st) = api.call("GET", &format!("/api/sessions/{id}"), VIEWER, None).await;
    assert_eq!(st["state"], "pending_approval");
    assert!(
        api.call("GET", &format!("/api/sessions/{id}/trials"), VIEWER, None)
            .await
            .1
            .as_array()
            .unwrap()
            .is_empty()
    );
    assert!(!console.control.busy());
    // An approval must name the exact plan: a wrong or missing id is refused.
    assert_eq!(preview["plan_id"].as_str().unwrap().len(), 64);
    for body in [Some(json!({"plan_id": "0".repeat(64)})), None] {
        let (s, v) = api
            .call("POST", &format!("/api/sessions/{id}/approve"), OPERATOR, body)
            .await;
        assert_eq!(s, 409, "{v}");
        assert_eq!(v["error"]["code"], "stale_plan", "{v}");
    }
    // Rejecting discards the plan.
    assert_eq!(
        api.call(
            "POST",
            &format!("/api/sessions/{id}/reject"),
            OPERATOR,
            Some(json!({"reason": "checking"}))
        )
        .await
        .0,
        200
    );
    assert_eq!(
        api.call("POST", &format!("/api/sessions/{id}/approve"), OPERATOR, None)
            .await
            .0,
        409
    );

    let mut e_norms = Vec::new();
    let mut samples_seen = 0;
    loop {
        let (s, p) = api
            .call("POST", &format!("/api/sessions/{id}/plan"), OPERATOR, None)
            .await;
        assert_eq!(s, 200, "{p}");
        // Every plan carries the check: a verdict, and either its reason
        // or the factor per axis.
        let c = &p["convergence"];
        match c["verdict"].as_str() {
            Some("unknown") => assert!(c["reason"].is_string(), "{c}"),
            Some("monotonic" | "not_monotonic") => {
                assert!(c["worst_factor"].as_f64().is_some_and(f64::is_finite), "{c}");
                assert_eq!(c["factor"].as_array().unwrap().len(), 6, "{c}");
            }
            other => panic!("verdict {other:?}: {c}"),
        }
        let (s, _) = api
            .call(
                "POST",
                &format!("/api/sessions/{id}/approve"),
                OPERATOR,
                Some(json!({"plan_id": p["plan_id"]})),
            )
            .await;
        assert_eq!(s, 202);
        let events = until(&mut ws, "trial_completed").await;
        // The start is heard before any of the trial's samples.
        let started = events
            .iter()
            .position(|e| e["type"] == "trial_started" && e["approved_by"] == "alice")
            .expect("trial_started");
        let first_sample = events.iter().position(|e| e["type"] == "sample");
        assert!(
            first_sample.is_none_or(|k| k > started),
            "sample at {first_sample:?} before trial_started at {started}"
        );
        samples_seen += events.iter().filter(|e| e["type"] == "sample").count();
        let done = events.last().unwrap();
        assert_eq!(done["outcome"], "completed");
        e_norms.push(done["e_norm"].as_f64().unwrap());
        console.wait_idle();
        let (_, st) = api.call("GET", &format!("/api/sessions/{id}"), VIEWER, None).await;
        if st["state"] == "converged" {
            assert!(st["stopped_because"].is_string());
            break;
        }
        assert_eq!(st["state"], "ready");
        assert!(e_norms.len() < 12, "did not converge: {e_norms:?}");
    }
    assert!(
        samples_seen > 100,
        "the viewer saw the trials live ({samples_seen} samples)"
    );
    assert!(
        e_norms[0] / e_norms.iter().cloned().fold(f64::INFINITY, f64::min) > 100.0,
        "{e_norms:?}"
    );

    // Trials with metrics, data as JSON and CSV, and an MCAP recording.
    let (_, trials) = api
        .call("GET", &format!("/api/sessions/{id}/trials"), VIEWER, None)
        .await;
    let trials = trials.as_array().unwrap().clone();
    assert_eq!(trials.len(), e_norms.len());
    assert_eq!(trials[0]["approved_by"], "alice");
    let (s, data) = api
        .call("GET", &format!("/api/sessions/{id}/trials/1"), VIEWER, None)
        .await;
    assert_eq!(s, 200);
    assert_eq!(data["data"]["times_s"].as_array().unwrap().len(), 721);
    let (s, csv) = api
        .bytes(&format!("/api/sessions/{id}/trials/1/data.csv"), VIEWER)
        .await;
    assert_eq!(s, 200);
    let csv = String::from_utf8(csv).unwrap();
    assert!(csv.starts_with("t,cmd_j01_hip_pitch,"));
    assert_eq!(csv.lines().count(), 722);
    let (s, mcap) = api
        .bytes(&format!("/api/sessions/{id}/trials/1/recording.mcap"), VIEWER)
        .await;
    assert_eq!(s, 200);
    let summary = mcap::Summary::read(&mcap).unwrap().expect("indexed summary");
    let topics: Vec<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
    for t in [
        "/tool/reference",
        "/tool/measured",
        "/tool/desired",
        "/joints/commanded",
        "/joints/measured",
        "/error/raw",
        "/error/filtered",
        "/trial/metrics",
        "/tf",
        "/tool/tf",
        "/robot_description",
        "/log",
    ] {
        assert!(topics.iter().any(|x| x == t), "{t} missing: {topics:?}");
    }
    let schemas: Vec<String> = summary.schemas.values().map(|s| s.name.clone()).collect();
    assert!(
        schemas.contains(&"foxglove.PoseInFrame".to_string())
            && schemas.contains(&"foxglove.FrameTransform".to_string())
    );
    assert!(!summary.chunk_indexes.is_empty());
    assert!(summary.chunk_indexes.iter().all(|c| c.compression == "zstd"));
    let messages = mcap::MessageStream::new(&mcap).unwrap().count();
    assert!(messages > 721 * 8, "{messages} messages");

    // A settings change is recorded; then the console restarts on the same data.
    let (s, _) = api
        .call(
            "PATCH",
            &format!("/api/sessions/{id}/settings"),
            OPERATOR,
            Some(json!({"gamma": 0.5, "max_trials": 20})),
        )
        .await;
    assert_eq!(s, 200);
    let (_, before) = api
        .call("POST", &format!("/api/sessions/{id}/plan"), OPERATOR, None)
        .await;
    drop(console);
    let restarted = common::server::console(dir.path());
    assert!(
        restarted.sessions.restore_failures().is_empty(),
        "{:?}",
        restarted.sessions.restore_failures()
    );
    let api2 = Api {
        base: spawn(restarted.clone()).await,
        http: reqwest::Client::new(),
    };
    let (_, st) = api2.call("GET", &format!("/api/sessions/{id}"), VIEWER, None).await;
    assert_eq!(st["trials"].as_array().unwrap().len(), trials.len());
    assert_eq!(st["changes"].as_array().unwrap().len(), 2);
    assert_eq!(st["settings"]["gamma"][0], 0.5);
    assert_eq!(st["state"], "ready", "a plan pending at shutdown is not kept");
    for (a, b) in st["trials"].as_array().unwrap().iter().zip(&trials) {
        assert_eq!(a["e_norm"], b["e_norm"]);
    }
    // The learner was rebuilt exactly: the same next command as before the restart.
    assert_eq!(api2.call("POST", "/api/control/take", OPERATOR, None).await.0, 200);
    let (_, after) = api2
        .call("POST", &format!("/api/sessions/{id}/plan"), OPERATOR, None)
        .await;
    assert_eq!(before["predicted_path"], after["predicted_path"]);
    assert_eq!(before["trial"], after["trial"]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn emergency_stop_mid_trial_holds_the_robot_and_keeps_the_data() {
    let dir = tempfile::tempdir().unwrap();
    let console = console_with(dir.path(), sim_hardware(Pacing::Realtime));
    let api = Api {
        base: spawn(console.clone()).await,
        http: reqwest::Client::new(),
    };
    let mut ws = viewer(&api.base, VIEWER).await;
    api.call("POST", "/api/control/take", OPERATOR, None).await;
    let (_, session) = api
        .call("POST", "/api/sessions", OPERATOR, Some(json!({"task": "glass"})))
        .await;
    let id = session["id"].as_u64().unwrap();
    let (s, _) = api
        .call(
            "POST",
            &format!("/api/sessions/{id}/notes"),
            OPERATOR,
            Some(json!({"text": "glass full, go slow"})),
        )
        .await;
    assert_eq!(s, 201);
    let (_, p) = api
        .call("POST", &format!("/api/sessions/{id}/plan"), OPERATOR, None)
        .await;
    assert_eq!(
        api.call(
            "POST",
            &format!("/api/sessions/{id}/approve"),
            OPERATOR,
            Some(json!({"plan_id": p["plan_id"]}))
        )
        .await
        .0,
        202
    );
    // Wait until the trial itself streams samples, then stop from the viewer.
    let mut samples = 0;
    while samples < 20 {
        if next_event(&mut ws).await["type"] == "sample" {
            samples += 1;
        }
    }
    assert_eq!(api.call("POST", "/api/estop", VIEWER, None).await.0, 200);
    let events = until(&mut ws, "trial_completed").await;
    let done = events.last().unwrap();
    assert_eq!(done["outcome"], "aborted");
    console.wait_idle();
    let (_, trials) = api
        .call("GET", &format!("/api/sessions/{id}/trials"), VIEWER, None)
        .await;
    let t = &trials[0];
    assert_eq!(t["abort_reason"], "emergency stop");
    let kept = t["samples"].as_u64().unwrap();
    assert!(kept > 0 && kept < 721, "partial trial kept: {kept} samples");
    assert_eq!(t["learned_from"], false);
    let (s, data) = api
        .call("GET", &format!("/api/sessions/{id}/trials/1"), VIEWER, None)
        .await;
    assert_eq!(s, 200);
    assert_eq!(data["data"]["times_s"].as_array().unwrap().len() as u64, kept);
    foxglove_shows_the_moving_robot(&dir.path().join("sessions/000001/trial-001.mcap"), kept, &p["plan_id"]);
    // Latched: nothing runs until the operator resets it; then the session goes on.
    let (_, p) = api
        .call("POST", &format!("/api/sessions/{id}/plan"), OPERATOR, None)
        .await;
    let (s, v) = api
        .call(
            "POST",
            &format!("/api/sessions/{id}/approve"),
            OPERATOR,
            Some(json!({"plan_id": p["plan_id"]})),
        )
        .await;
    assert_eq!(s, 409, "{v}");
    assert!(v["error"]["message"].as_str().unwrap().contains("emergency stop"));
    assert_eq!(api.call("POST", "/api/estop/reset", OPERATOR, None).await.0, 200);
    let (_, p) = api
        .call("GET", &format!("/api/sessions/{id}/pending"), VIEWER, None)
        .await;
    assert_eq!(p["trial"], 2, "the session continues with the next trial");
    // Abort in the pending state drops the plan.
    let (s, v) = api
        .call("POST", &format!("/api/sessions/{id}/abort"), OPERATOR, None)
        .await;
    assert_eq!(s, 200);
    assert_eq!(v["state"], "ready");
}

/// What Foxglove needs to draw the stopped trial as a moving robot, read by
/// Python's `mcap` reader: the URDF (attachment, metadata, topic), every
/// link on `/tf` at each kept sample, the settings, and the approval, note
/// and e-stop as `foxglove.Log`.
fn foxglove_shows_the_moving_robot(path: &std::path::Path, kept: u64, plan_id: &Value) {
    let script = r#"
import json, sys
from mcap.reader import make_reader
out = {"attachments": [], "metadata": {}, "tf": [], "logs": [], "description": ""}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for a in reader.iter_attachments():
        out["attachments"].append({"name": a.name, "media_type": a.media_type, "data": a.data.decode()})
    for m in reader.iter_metadata():
        out["metadata"][m.name] = dict(m.metadata)
    for schema, channel, message in reader.iter_messages():
        if channel.topic == "/tf" and schema.name == "foxglove.FrameTransforms":
            v = json.loads(message.data)
            out["tf"].append(sorted(t["child_frame_id"] for t in v["transforms"]))
        elif channel.topic == "/log" and schema.name == "foxglove.Log":
            v = json.loads(message.data)
            out["logs"].append([v["name"], v["level"], v["message"]])
        elif channel.topic == "/robot_description":
            out["description"] = json.loads(message.data)["data"]
print(json.dumps(out))
"#;
    let Some(v) = common::python_mcap(script, path) else {
        return;
    };
    let robot = common::humanoid();
    let urdf = std::fs::read_to_string(common::repo().join("assets/humanoid/humanoid.urdf")).unwrap();
    let attachments = v["attachments"].as_array().unwrap();
    assert_eq!(attachments.len(), 1, "{attachments:?}");
    assert_eq!(attachments[0]["name"], "robot.urdf");
    assert_eq!(attachments[0]["data"], urdf.as_str());
    assert_eq!(v["metadata"]["robot_description"]["urdf"], urdf.as_str());
    // The topic's URDF draws a stick figure for links without visuals; its kinematics are the same.
    let display = v["description"].as_str().unwrap();
    assert_eq!(
        display.matches("<visual").count(),
        robot.tree.joints.len() * 2 + 1 - fixed_zero_offsets(&robot)
    );
    let again =
        ilc_core::kinematics::LinkTree::from_urdf(display, &robot.config.controlled_joints, &robot.config.reference)
            .unwrap();
    assert_eq!(again.joints.len(), robot.tree.joints.len());
    let settings = &v["metadata"]["settings"];
    assert_eq!(settings["law"], "paper", "{settings}");
    assert_eq!(settings["operator"], "alice", "{settings}");
    assert_eq!(&settings["plan_id"], plan_id);
    for key in ["gamma", "filter_cutoff_hz", "patience", "max_trials"] {
        assert!(settings[key].is_string(), "settings lack {key}: {settings}");
    }
    // Every link but the URDF root is some joint's child; the root hangs off `base`.
    let mut links: Vec<String> = robot.tree.joints.iter().map(|j| j.child.clone()).collect();
    links.push(robot.tree.root.clone());
    links.sort();
    let tf = v["tf"].as_array().unwrap();
    assert_eq!(tf.len() as u64, kept, "one FrameTransforms per sample");
    for frames in tf {
        let frames: Vec<String> = serde_json::from_value(frames.clone()).unwrap();
        assert_eq!(frames, links);
    }
    let logs = v["logs"].as_array().unwrap();
    let names: Vec<&str> = logs.iter().map(|l| l[0].as_str().unwrap()).collect();
    assert_eq!(names, ["note", "approval", "estop"], "{logs:?}");
    assert_eq!(logs[2][1], 4, "an e-stop is logged as an error");
    assert!(logs[0][2].as_str().unwrap().contains("glass full, go slow"));
}

/// Joints whose origin coincides with their parent's frame get no rod.
fn fixed_zero_offsets(robot: &ilc_console::config::LoadedRobot) -> usize {
    robot
        .tree
        .joints
        .iter()
        .filter(|j| j.origin.translation.vector.norm() < 1e-4)
        .count()
}
