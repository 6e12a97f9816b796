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
    #[error("motion capture I/O failed: {0}")]
    Io(String),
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
}
