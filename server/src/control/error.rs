//! Why the robot side refused an action. The console's error converts
//! these into its own variants (`error.rs`), so the HTTP layer still
//! chooses status codes in one place.

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ControlError {
    #[error("the console is shutting down")]
    ShuttingDown,
    #[error("the emergency stop is latched; reset it first")]
    EstopLatched,
    /// The link cannot take motion now (no controller listens, say).
    #[error("the robot link is not ready: {0}")]
    LinkNotReady(String),
    #[error("another trial is executing on the robot")]
    RobotBusy,
    #[error("a trial is still stopping")]
    TrialStopping,
    #[error("the control thread has stopped")]
    ThreadGone,
}
