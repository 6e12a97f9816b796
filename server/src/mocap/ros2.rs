//! Motion capture from a ROS 2 `geometry_msgs/PoseStamped` topic, as
//! `vrpn_mocap`, `natnet_ros2` and `mocap4r2` publish rigid bodies: the
//! pose is `base_from_world · world_from_body · body_from_tool`, the capture
//! time the message's `header.stamp` on the console's clock.

use crate::bad_setting::BadSetting;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use ilc_core::kinematics::Pose;
use ilc_core::nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::Deserialize;

use super::placement::{Offset, Placement, UpAxis};
use super::source::{MocapError, MocapFrame, MocapHealth, MocapSource};
use crate::ros2::msgs::PoseStamped;
use crate::ros2::{Participant, Qos, Reliability, StampClock, Subscription, TopicHealth};

fn default_rate() -> f64 {
    120.0
}
fn default_qos() -> Reliability {
    Reliability::BestEffort
}

/// `[server.mocap]` with `kind = "ros2"` (DDS settings in `[server.ros2]`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Ros2MocapConfig {
    /// The tool's rigid body (`/vrpn_mocap/tool/pose`, say).
    pub pose_topic: String,
    /// `"best_effort"` (default: sensor data) or `"reliable"`.
    #[serde(default = "default_qos")]
    pub qos: Reliability,
    /// The tool frame in the rigid-body frame.
    #[serde(default)]
    pub body_from_tool: Offset,
    /// Registration: the mocap world frame in the robot base frame.
    #[serde(default)]
    pub base_from_world: Offset,
    /// The mocap world's vertical axis, as for NatNet.
    #[serde(default)]
    pub up_axis: UpAxis,
    /// The stream's nominal rate (Hz, 1–2000).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
}

impl Ros2MocapConfig {
    /// Where the tool and the mocap world sit.
    pub fn placement(&self) -> Placement {
        Placement {
            body_from_tool: self.body_from_tool.clone(),
            base_from_world: self.base_from_world.clone(),
            up_axis: self.up_axis,
        }
    }

    pub fn validate(&self) -> Result<(), BadSetting> {
        crate::ros2::dds_topic_name(&self.pose_topic)
            .map_err(|e| BadSetting::new("[server.mocap] pose_topic:", e.to_string()))?;
        if !(self.rate_hz.is_finite() && (1.0..=2000.0).contains(&self.rate_hz)) {
            return Err(BadSetting::new(
                "[server.mocap] rate_hz",
                format!("must be within 1–2000, got {}", self.rate_hz),
            ));
        }
        Ok(())
    }
}

/// Silence for longer than this, in a trial, aborts it.
const SILENCE: Duration = Duration::from_millis(500);
/// Frames without the tool for longer than this abort a trial.
const UNTRACKED: Duration = Duration::from_secs(1);
/// Frames kept between polls (the last minute at 120 Hz).
const MAX_BUFFERED: usize = 8192;
/// The reader's own history: what arrives between two idle heartbeats.
const READER_DEPTH: i32 = 64;

struct Inner {
    poses: Subscription<PoseStamped>,
    frames: Vec<MocapFrame>,
    frames_total: u64,
    untracked: u64,
    untracked_since: Option<Instant>,
    /// Discovery's view of the topic at the last `health`.
    topic: TopicHealth,
    stamps: StampClock,
}

pub struct Ros2Mocap {
    inner: Mutex<Inner>,
    rate_hz: f64,
    base_from_world: Pose,
    body_from_tool: Pose,
    description: String,
}

/// A message's pose, or `None` for a quaternion that is no rotation (how
/// some drivers say "not tracked").
fn world_from_body(m: &PoseStamped) -> Option<Pose> {
    let p = &m.pose;
    let q = Quaternion::new(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z);
    let n = q.norm();
    if !(n.is_finite() && n > 1e-6) {
        return None;
    }
    Some(Pose::from_parts(
        Translation3::new(p.position.x, p.position.y, p.position.z),
        UnitQuaternion::from_quaternion(q),
    ))
}

impl Ros2Mocap {
    pub fn open(participant: &Participant, config: &Ros2MocapConfig) -> Result<Ros2Mocap, MocapError> {
        config.validate().map_err(|e| MocapError::Io(e.to_string()))?;
        let qos = Qos {
            reliability: config.qos,
            depth: READER_DEPTH,
        };
        let poses =
            Subscription::new(participant, &config.pose_topic, qos).map_err(|e| MocapError::Io(e.to_string()))?;
        let topic = poses.health();
        Ok(Ros2Mocap {
            inner: Mutex::new(Inner {
                poses,
                frames: Vec::new(),
                frames_total: 0,
                untracked: 0,
                untracked_since: None,
                topic,
                stamps: StampClock::default(),
            }),
            rate_hz: config.rate_hz,
            base_from_world: config.placement().registration(),
            body_from_tool: config.placement().body_from_tool.pose(),
            description: format!("ros2 {} ({})", config.pose_topic, participant.describe()),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Moves what arrived into the frame buffer.
    fn drain(&self, inner: &mut Inner) {
        let now_s = crate::clock::now_s();
        let unix_now = crate::clock::unix_s_now();
        let now = Instant::now();
        for m in inner.poses.take(MAX_BUFFERED) {
            let capture_time_s = inner
                .stamps
                .console_s(&m.header.stamp, now_s, unix_now, inner.poses.topic());
            let pose = world_from_body(&m).map(|w| self.base_from_world * w * self.body_from_tool);
            if pose.is_some() {
                inner.untracked_since = None;
            } else {
                inner.untracked += 1;
                inner.untracked_since.get_or_insert(now);
            }
            inner.frames_total += 1;
            inner.frames.push(MocapFrame { capture_time_s, pose });
        }
        // Between trials nobody polls: keep the newest frames only.
        if inner.frames.len() > MAX_BUFFERED {
            let excess = inner.frames.len() - MAX_BUFFERED / 2;
            inner.frames.drain(..excess);
        }
    }
}

impl MocapSource for Ros2Mocap {
    fn poll(&mut self) -> Result<Vec<MocapFrame>, MocapError> {
        let mut inner = self.lock();
        self.drain(&mut inner);
        if inner.topic.matched == 0 && !inner.topic.unmatched.is_empty() {
            return Err(MocapError::Incompatible(format!(
                "{}: {}",
                inner.topic.topic,
                inner.topic.unmatched.join("; ")
            )));
        }
        if inner.poses.last_arrival().is_some_and(|t| t.elapsed() > SILENCE) {
            return Err(MocapError::Silent);
        }
        if inner.untracked_since.is_some_and(|t| t.elapsed() > UNTRACKED) {
            return Err(MocapError::Untracked);
        }
        Ok(std::mem::take(&mut inner.frames))
    }
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }
    fn describe(&self) -> String {
        self.description.clone()
    }
    /// Asks discovery (the idle heartbeat calls this, never a trial's
    /// period): `poll` refuses on what it said last.
    fn health(&self) -> MocapHealth {
        let mut inner = self.lock();
        self.drain(&mut inner);
        let topic = inner.poses.health();
        inner.topic = topic.clone();
        MocapHealth {
            rate_hz: topic.rate_hz.unwrap_or(0.0),
            frames: inner.frames_total,
            untracked_frames: inner.untracked,
            malformed: topic.malformed,
            last_error: inner.poses.last_error().map(str::to_string),
            last_frame_age_ms: topic.last_message_age_ms,
            topic: Some(topic),
            ..MocapHealth::default()
        }
    }
    fn registration(&self) -> (Pose, Pose) {
        (self.base_from_world, self.body_from_tool)
    }
}
