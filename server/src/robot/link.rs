//! The robot link trait.

/// What the robot says it is doing.
pub use ilc_formats::link::RobotStatus;

/// Measured joint positions at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct JointState {
    /// Time on the console's clock (s).
    pub time_s: f64,
    /// Sequence number of the last command the robot had applied.
    pub command_seq: u64,
    /// Controlled joints, config order (rad or m), as the robot's sensors report them.
    pub positions: Vec<f64>,
    pub status: RobotStatus,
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
    #[error("the robot acknowledged command {acked}, {periods} periods behind command {sent}")]
    NotAcknowledged { sent: u64, acked: u64, periods: usize },
    #[error("no session with the robot: it has not answered the console's hello")]
    NoSession,
    /// Nothing subscribes to the topic the commands go to.
    #[error("no controller is listening on {topic}")]
    NoListener { topic: String },
}

/// Transport counters of a link (zero for in-process backends).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct LinkStats {
    pub commands_sent: u64,
    pub states_received: u64,
    /// State datagrams that never arrived (gaps in their sequence numbers).
    pub lost: u64,
    /// Datagrams refused because their seq was not above the newest of
    /// their session: replays (and reordered datagrams, which are too late).
    pub replayed: u64,
    /// Datagrams of another session (an earlier run of either end, an
    /// unanswered handshake) or welcomes to no hello of this console: refused.
    pub foreign_session: u64,
    /// Datagrams held back longer than the protocol allows: refused.
    pub stale: u64,
    /// State datagrams that arrived more than two periods after they were sent.
    pub late: u64,
    /// Datagrams that did not decode.
    pub malformed: u64,
    pub heartbeats_received: u64,
    /// Datagrams from other addresses than the robot's (dropped).
    pub stray: u64,
    /// Datagrams whose authentication tag was missing or wrong (dropped).
    pub unauthenticated: u64,
    /// Hellos sent (one per 100 ms while the robot does not answer).
    pub hellos_sent: u64,
    /// Sessions opened: 1 after connecting, one more after each restart of
    /// either end.
    pub sessions: u64,
    /// The largest round trip measured in the current session (µs; 0 before
    /// one): the hello → welcome exchange, then command → acknowledging state.
    pub round_trip_us: u64,
    /// Periods a command may go unacknowledged now: `ack_periods` plus the
    /// measured round trip, in periods.
    pub ack_window_periods: u64,
}

impl LinkStats {
    /// The measured round trip in whole control periods (nearest; 0 before
    /// one is measured): what the acknowledgement window and the holding
    /// grace add to their configured periods.
    pub fn round_trip_periods(&self, period_s: f64) -> usize {
        round_trip_periods(std::time::Duration::from_micros(self.round_trip_us), period_s)
    }
}

/// `round_trip` in whole periods of `period_s` (nearest).
pub fn round_trip_periods(round_trip: std::time::Duration, period_s: f64) -> usize {
    (round_trip.as_secs_f64() / period_s).round() as usize
}

/// How the link's datagrams are protected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LinkSecurity {
    /// Inside the console's process (the simulator): nothing on a network.
    #[default]
    InProcess,
    /// Per-session HMAC-SHA256 keys, replays refused.
    Authenticated,
    /// `insecure_no_key = true`: replays are refused, but anyone on the
    /// robot network can command or impersonate the robot.
    InsecureNoKey,
    /// ROS 2 over plain DDS (no DDS Security), as ROS 2 runs without SROS2:
    /// anyone on the DDS domain can command or impersonate the robot.
    UnsecuredDds,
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
    /// Tells an idle robot the console is alive (and where to send states).
    fn heartbeat(&mut self) -> Result<(), LinkError> {
        Ok(())
    }
    /// Whether the link needs the whole approved motion before its first
    /// period (a trajectory controller); then `plan` is called with it.
    fn wants_plan(&self) -> bool {
        false
    }
    /// The motion the next `send`s will stream, one row per period: the
    /// link may send it ahead, and must refuse any other command.
    fn plan(&mut self, _rows: &[Vec<f64>]) -> Result<(), LinkError> {
        Ok(())
    }
    /// Whether motion could start now (e.g. a controller listens): approval
    /// is refused with this error while it is one.
    fn readiness(&self) -> Result<(), LinkError> {
        Ok(())
    }
    /// The link's ROS 2 topics as discovery sees them (none for others).
    fn topics(&self) -> Vec<crate::ros2::TopicHealth> {
        Vec::new()
    }
    /// Transport counters.
    fn stats(&self) -> LinkStats {
        LinkStats::default()
    }
    /// How the datagrams are protected.
    fn security(&self) -> LinkSecurity {
        LinkSecurity::InProcess
    }
    /// A short name for status displays (`simulator`, `udp 10.0.0.2:7400`).
    fn describe(&self) -> String {
        "robot".into()
    }
}
