//! The robot link: streaming joint-position commands at the control rate and
//! reading measured joint positions. One small trait; backends (the embedded
//! simulator, a UDP controller) implement it, and [`SafeLink`] wraps any of
//! them with limits.

mod link;
pub mod link_check;
mod ros2;
mod safety;
mod udp;

pub use link::{JointState, LinkError, LinkSecurity, LinkStats, RobotLink, RobotStatus};
pub use ros2::{MAX_TRAJECTORY_BYTES, Ros2Link, Ros2LinkConfig, Ros2Mode};
pub use safety::{SafeLink, SafetyLimits};
pub use udp::{UdpLink, UdpLinkOptions, fresh_nonce};
