//! ROS 2 from the console's own process: DDS (RustDDS, a maintained pure-Rust
//! implementation) with ROS 2's topic and type naming, CDR messages and QoS
//! profiles, so that ros2_control controllers and mocap drivers are reached
//! without a ROS installation or a bridge. The robot link (`robot::ros2`),
//! the mocap source (`mocap::ros2`) and `robot-sim --ros2` build on it.

mod discovery;
pub mod msgs;
mod stamps;
mod topic;

pub use discovery::{Discovery, MAX_DOMAIN_ID, Participant, Ros2Config, Ros2Error};
pub use stamps::{MAX_STAMP_SKEW_S, StampClock};
pub use topic::{
    BadTopicName, MAX_TOPIC_CHARS, Publisher, Qos, Reliability, Subscription, TopicHealth, dds_topic_name,
};
