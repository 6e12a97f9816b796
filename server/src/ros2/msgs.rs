//! The ROS 2 messages the console speaks, field for field as their `.msg`
//! files declare them: serde's order is CDR's order, which is the wire
//! layout every ROS 2 middleware uses (XCDR1, final types).

use serde::{Deserialize, Serialize};

/// A ROS 2 message: its DDS type name (`pkg::msg::dds_::Name_`).
pub trait Message: Serialize + for<'de> Deserialize<'de> + Send + 'static {
    const TYPE_NAME: &'static str;
}

/// `builtin_interfaces/msg/Time`: wall-clock time since the Unix epoch.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// From seconds since the Unix epoch (negative values clamp to 0).
    pub fn from_unix_s(s: f64) -> Time {
        let s = s.max(0.0);
        let sec = s.floor();
        Time {
            sec: sec.min(i32::MAX as f64) as i32,
            nanosec: (((s - sec) * 1e9) as u32).min(999_999_999),
        }
    }
    pub fn unix_s(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
    /// A zero stamp: the publisher did not fill it.
    pub fn is_zero(&self) -> bool {
        self.sec == 0 && self.nanosec == 0
    }
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

impl Duration {
    pub fn from_s(s: f64) -> Duration {
        let t = Time::from_unix_s(s);
        Duration {
            sec: t.sec,
            nanosec: t.nanosec,
        }
    }
    pub fn s(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `sensor_msgs/msg/JointState`, as `joint_state_broadcaster` publishes it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl Message for JointState {
    const TYPE_NAME: &'static str = "sensor_msgs::msg::dds_::JointState_";
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    pub label: String,
    pub size: u32,
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    pub dim: Vec<MultiArrayDimension>,
    pub data_offset: u32,
}

/// `std_msgs/msg/Float64MultiArray`: what `forward_command_controller`
/// takes, one value per joint in the controller's joint order.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    pub layout: MultiArrayLayout,
    pub data: Vec<f64>,
}

impl Message for Float64MultiArray {
    const TYPE_NAME: &'static str = "std_msgs::msg::dds_::Float64MultiArray_";
}

/// `trajectory_msgs/msg/JointTrajectoryPoint`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub accelerations: Vec<f64>,
    pub effort: Vec<f64>,
    pub time_from_start: Duration,
}

/// `trajectory_msgs/msg/JointTrajectory`, as `joint_trajectory_controller`
/// takes it on its topic. No points: stop and hold where you are.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    pub header: Header,
    pub joint_names: Vec<String>,
    pub points: Vec<JointTrajectoryPoint>,
}

impl Message for JointTrajectory {
    const TYPE_NAME: &'static str = "trajectory_msgs::msg::dds_::JointTrajectory_";
}

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`, as `vrpn_mocap`, `natnet_ros2` and
/// `mocap4r2` publish a rigid body.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

impl Message for PoseStamped {
    const TYPE_NAME: &'static str = "geometry_msgs::msg::dds_::PoseStamped_";
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_round_trips_to_the_nanosecond() {
        let t = Time::from_unix_s(1_765_000_000.25);
        assert_eq!(t.sec, 1_765_000_000);
        assert!((t.nanosec as f64 - 2.5e8).abs() < 1e3);
        assert!((t.unix_s() - 1_765_000_000.25).abs() < 1e-6);
        assert_eq!(Time::from_unix_s(-3.0), Time::default());
        assert!((Duration::from_s(8.5).s() - 8.5).abs() < 1e-9);
    }
}
