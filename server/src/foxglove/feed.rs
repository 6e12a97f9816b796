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
use crate::recording::schemas::{error_json, frame, joints_json, link_transforms};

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
