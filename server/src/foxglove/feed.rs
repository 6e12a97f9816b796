//! A trial's live messages for Foxglove clients: built once per sample on
//! the trial's fan-out thread (never the control thread), only while a
//! client watches, and handed to every client through one bounded
//! broadcast; a client that falls behind skips what it missed. Console
//! events (approvals, trial ends, notes, e-stops) become `/log` and
//! `/trial/metrics` messages in each client's own task.

use std::sync::Arc;

use ilc_core::kinematics::pose_error;
use serde_json::{Value, json};
use tokio::sync::broadcast;

use super::channels::Topic;
use crate::control::QueuedSample;
use crate::recording::RecordingHeader;
use crate::recording::schemas::{error_json, frame, joints_json, link_transforms, stamp};

/// Messages waiting for the slowest client before it skips (about 4 s of
/// a 120 Hz trial at 8 messages a period).
pub const FEED_CAPACITY: usize = 4096;

/// One message on one channel.
#[derive(Debug)]
pub struct LiveMessage {
    pub topic: Topic,
    /// Log time (ns since the Unix epoch).
    pub log_ns: u64,
    /// JSON text.
    pub payload: Vec<u8>,
}

#[derive(Clone)]
pub struct LiveFeed {
    tx: broadcast::Sender<Arc<LiveMessage>>,
    /// `/robot_description`, sent to each client that subscribes to it.
    robot_description: Option<Arc<LiveMessage>>,
}

impl LiveFeed {
    /// A feed of the robot whose display URDF is `urdf`.
    pub fn new(capacity: usize, urdf: Option<&str>) -> LiveFeed {
        LiveFeed {
            tx: broadcast::channel(capacity).0,
            robot_description: urdf.map(|u| {
                Arc::new(LiveMessage {
                    topic: Topic::RobotDescription,
                    log_ns: crate::clock::unix_ns_now(),
                    payload: json!({ "data": u }).to_string().into_bytes(),
                })
            }),
        }
    }

    /// Whether any client listens (nothing is built otherwise).
    pub fn watching(&self) -> bool {
        self.tx.receiver_count() > 0
    }

    pub fn subscribe(&self) -> broadcast::Receiver<Arc<LiveMessage>> {
        self.tx.subscribe()
    }

    pub fn robot_description(&self) -> Option<Arc<LiveMessage>> {
        self.robot_description.clone()
    }

    /// Never blocks; without clients the message is dropped.
    pub fn publish(&self, topic: Topic, log_ns: u64, v: &Value) {
        if self.watching() {
            let _ = self.tx.send(Arc::new(LiveMessage {
                topic,
                log_ns,
                payload: v.to_string().into_bytes(),
            }));
        }
    }
}

/// What one trial's fan-out feeds to Foxglove.
pub struct LiveTrial {
    pub feed: LiveFeed,
    pub header: Arc<RecordingHeader>,
}

impl LiveTrial {
    /// One sample's messages: joints, links, the tool's reference and
    /// command, the mocap frames that arrived with it, and the live error.
    pub fn sample(&self, s: &QueuedSample<'_>) {
        let f = &self.feed;
        if !f.watching() {
            return;
        }
        let (h, ns, j) = (&self.header, s.unix_ns, s.index);
        f.publish(
            Topic::JointsCommanded,
            ns,
            &joints_json(ns, j, None, &h.joint_names, s.commanded),
        );
        f.publish(
            Topic::JointsMeasured,
            ns,
            &joints_json(ns, j, Some(s.time_s), &h.joint_names, s.measured),
        );
        if let Some(robot) = &h.robot {
            f.publish(Topic::Tf, ns, &link_transforms(&robot.tree, ns, s.measured));
        }
        let reference = h.reference.get(j);
        if let Some(r) = reference {
            f.publish(Topic::ToolReference, ns, &frame(ns, r));
        }
        if let Some(d) = h.desired.get(j) {
            f.publish(Topic::ToolDesired, ns, &frame(ns, d));
        }
        // Each mocap frame of the period at its capture instant (the mocap's own rate).
        for m in s.frames {
            if let Some(p) = &m.pose {
                let capture_ns = (ns as f64 - (s.time_s - m.capture_time_s) * 1e9).max(0.0) as u64;
                f.publish(Topic::ToolMeasured, capture_ns, &frame(capture_ns, p));
            }
        }
        if let (Some(p), Some(r)) = (&s.latest_pose, reference) {
            f.publish(Topic::ErrorRaw, ns, &error_json(ns, j, &pose_error(r, p), false));
        }
    }
}

/// Log levels of `foxglove.Log`.
const INFO: u8 = 2;
const WARNING: u8 = 3;
const ERROR: u8 = 4;

fn log(ns: u64, level: u8, message: String) -> (Topic, Value) {
    (
        Topic::Log,
        json!({"timestamp": stamp(ns), "level": level, "message": message, "name": "ilc-console", "file": "", "line": 0}),
    )
}

/// The Foxglove messages a console event (its WebSocket JSON) stands for;
/// none for live samples (the feed carries those) and state changes.
pub fn event_messages(text: &str, ns: u64) -> Vec<(Topic, Value)> {
    // The tag comes first: samples, the only frequent events, are skipped unparsed.
    if text.starts_with(r#"{"type":"sample""#) || text.starts_with(r#"{"type":"session_state""#) {
        return Vec::new();
    }
    let Ok(e) = serde_json::from_str::<Value>(text) else {
        return Vec::new();
    };
    let s = |k: &str| e[k].as_str().map(str::to_string).unwrap_or_default();
    let n = |k: &str| e[k].as_u64().unwrap_or(0);
    match e["type"].as_str().unwrap_or("") {
        "trial_started" => vec![log(
            ns,
            INFO,
            format!(
                "session {} trial {}: approved by {}, started ({} samples)",
                n("session"),
                n("trial"),
                s("approved_by"),
                n("samples")
            ),
        )],
        "trial_completed" => {
            let e_norm = e["e_norm"].as_f64();
            vec![
                (
                    Topic::TrialMetrics,
                    json!({"session_id": n("session"), "trial": n("trial"), "outcome": e["outcome"], "e_norm": e_norm}),
                ),
                log(
                    ns,
                    INFO,
                    format!(
                        "session {} trial {}: {}{}",
                        n("session"),
                        n("trial"),
                        s("outcome"),
                        e_norm.map(|v| format!(", e_norm {v:.4}")).unwrap_or_default()
                    ),
                ),
            ]
        }
        "emergency_stop" => vec![log(
            ns,
            ERROR,
            if e["latched"].as_bool() == Some(true) {
                format!("EMERGENCY STOP by {}", s("by"))
            } else {
                format!("emergency stop reset by {}", s("by"))
            },
        )],
        "note_added" => vec![log(
            ns,
            INFO,
            format!(
                "note by {} on session {}{}: {}",
                s("by"),
                n("session"),
                e["trial"].as_u64().map(|t| format!(" trial {t}")).unwrap_or_default(),
                s("text")
            ),
        )],
        "settings_changed" => vec![log(
            ns,
            INFO,
            format!(
                "session {}: {} set {} = {}",
                n("session"),
                s("by"),
                s("field"),
                e["value"]
            ),
        )],
        "control" => vec![log(
            ns,
            if e["taken_from"].is_string() { WARNING } else { INFO },
            match (e["holder"].as_str(), e["taken_from"].as_str()) {
                (Some(h), Some(from)) => format!("control taken by {h} from {from} ({})", s("reason")),
                (Some(h), None) => format!("control taken by {h}"),
                (None, _) => "control released".to_string(),
            },
        )],
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn console_events_become_logs_and_metrics() {
        let m = event_messages(
            r#"{"type":"trial_completed","session":3,"trial":2,"outcome":"completed","e_norm":0.0125,"learned_from":true}"#,
            1,
        );
        assert_eq!(m[0].0, Topic::TrialMetrics);
        assert_eq!(m[0].1["e_norm"], 0.0125);
        assert!(m[1].1["message"].as_str().unwrap().contains("e_norm 0.0125"));
        let m = event_messages(r#"{"type":"emergency_stop","by":"vic","latched":true}"#, 1);
        assert_eq!(
            (m[0].1["level"].as_u64(), m[0].1["message"].as_str()),
            (Some(4), Some("EMERGENCY STOP by vic"))
        );
        assert!(event_messages(r#"{"type":"sample","session":1}"#, 1).is_empty());
    }
}
