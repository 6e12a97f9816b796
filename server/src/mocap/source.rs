//! The motion-capture source trait.

use ilc_core::kinematics::Pose;

/// One motion-capture frame of the tool, already in the robot base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MocapFrame {
    /// Capture time on the console's clock (s), latency already removed.
    pub capture_time_s: f64,
    /// The tool pose, or `None` when tracking was lost (occlusion, too few markers).
    pub pose: Option<Pose>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MocapError {
    #[error("motion capture is silent")]
    Silent,
    /// Datagrams arrive but none decodes: a version or format mismatch.
    #[error("motion capture sends only malformed packets (last: {0})")]
    Malformed(String),
    /// Frames arrive but the tool is in none of them.
    #[error("motion capture does not track the tool (frames arrive, the rigid body is not in them or not tracked)")]
    Untracked,
    #[error("motion capture I/O failed: {0}")]
    Io(String),
    /// The stream is published, but in a way the console cannot receive
    /// (a ROS 2 QoS or type mismatch): nothing would arrive in the trial.
    #[error("motion capture cannot be received: {0}")]
    Incompatible(String),
}

/// How the mocap stream is doing, between and during trials (`/api/status`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct MocapHealth {
    /// Frames received per second, over the last second.
    pub rate_hz: f64,
    /// Frames decoded since the source started.
    pub frames: u64,
    /// Frames without a tool pose (the rigid body untracked or absent).
    pub untracked_frames: u64,
    /// Datagrams that did not decode.
    pub malformed: u64,
    /// Datagrams from another address than the mocap server's (dropped).
    pub foreign: u64,
    /// Frames accepted although they departed from the published layout.
    pub tolerated: u64,
    /// Why the last malformed datagram did not decode.
    pub last_error: Option<String>,
    /// Capture-to-transmit latency of the last frame (ms), as the server reports it.
    pub latency_ms: Option<f64>,
    /// Time since the last frame (ms); `None` before the first.
    pub last_frame_age_ms: Option<f64>,
    /// The ROS 2 pose topic as discovery sees it (ROS 2 sources only).
    pub topic: Option<crate::ros2::TopicHealth>,
}

/// A stream of tool frames.
pub trait MocapSource: Send {
    /// Frames that arrived since the last call, in capture order.
    fn poll(&mut self) -> Result<Vec<MocapFrame>, MocapError>;
    /// Nominal frame rate (Hz).
    fn rate_hz(&self) -> f64;
    /// A short name for status displays.
    fn describe(&self) -> String {
        "mocap".into()
    }
    /// The stream's health; sources that cannot tell report defaults.
    fn health(&self) -> MocapHealth {
        MocapHealth::default()
    }
    /// `(base_from_world, body_from_tool)` the source applies to what it
    /// measures (identity for sources that measure the tool in the base frame).
    fn registration(&self) -> (Pose, Pose) {
        (Pose::identity(), Pose::identity())
    }
    /// Lets `duration_s` pass while nothing is commanded: real sources do
    /// nothing (time passes anyway), a simulated one advances its clock.
    fn idle(&mut self, _duration_s: f64) {}
}
