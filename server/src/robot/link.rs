//! The robot link trait.

/// Measured joint positions at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct JointState {
    /// Time on the console's clock (s).
    pub time_s: f64,
    /// Sequence number of the last command the robot had applied.
    pub command_seq: u64,
    /// Controlled joints, config order (rad or m), as the robot's sensors report them.
    pub positions: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkError {
    #[error("the robot link is silent: no state for {silent_ms:.0} ms")]
    Silent { silent_ms: f64 },
    #[error("command has {got} joints, the robot has {expected}")]
    JointCount { expected: usize, got: usize },
    #[error("command refused by the safety limits: {0}")]
    Safety(String),
    #[error("robot link I/O failed: {0}")]
    Io(String),
    #[error("the robot is stopped")]
    Stopped,
}

/// A joint-position robot at the control rate. `send` is called once per
/// control period; `state` returns the most recent measurement.
pub trait RobotLink: Send {
    /// Joints in command order.
    fn joint_count(&self) -> usize;
    /// Control period (s), 1/120 by default.
    fn period_s(&self) -> f64;
    /// Streams one command (sequence numbers increase by one per period).
    fn send(&mut self, seq: u64, positions: &[f64]) -> Result<(), LinkError>;
    /// Latest measured state.
    fn state(&mut self) -> Result<JointState, LinkError>;
    /// Holds the current position until told otherwise.
    fn hold(&mut self) -> Result<(), LinkError>;
}
