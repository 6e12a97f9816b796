//! The channels the live view advertises: the recording's topics and
//! schemas (Foxglove's own where one exists), with fixed ids.

use std::sync::OnceLock;

use crate::recording::schemas;

/// A live topic; its number is its channel id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum Topic {
    /// The URDF (with stick-figure visuals), sent to each new subscriber.
    RobotDescription = 1,
    /// Every link from the measured joints.
    Tf = 2,
    /// The tool as mocap sees it, each frame at its capture instant.
    ToolMeasured = 3,
    ToolReference = 4,
    /// The commanded task-space path `X_des` of this trial.
    ToolDesired = 5,
    JointsCommanded = 6,
    JointsMeasured = 7,
    /// `X_ref − X_act` from the newest mocap pose (a live estimate).
    ErrorRaw = 8,
    /// Each trial's e_norm and outcome.
    TrialMetrics = 9,
    /// Approvals, trial starts and ends, notes, e-stops, control changes.
    Log = 10,
}

pub struct Channel {
    pub topic: Topic,
    pub name: &'static str,
    pub schema_name: &'static str,
    pub schema: String,
}

impl Topic {
    pub fn id(self) -> u32 {
        self as u32
    }
}

/// Every advertised channel, in id order.
pub fn channels() -> &'static [Channel] {
    static ALL: OnceLock<Vec<Channel>> = OnceLock::new();
    ALL.get_or_init(|| {
        let c = |topic, name, schema_name, schema: String| Channel {
            topic,
            name,
            schema_name,
            schema,
        };
        vec![
            c(
                Topic::RobotDescription,
                "/robot_description",
                "std_msgs/String",
                schemas::string().to_string(),
            ),
            c(
                Topic::Tf,
                "/tf",
                "foxglove.FrameTransforms",
                schemas::frame_transforms(),
            ),
            c(
                Topic::ToolMeasured,
                "/tool/measured",
                "foxglove.PoseInFrame",
                schemas::pose_in_frame(),
            ),
            c(
                Topic::ToolReference,
                "/tool/reference",
                "foxglove.PoseInFrame",
                schemas::pose_in_frame(),
            ),
            c(
                Topic::ToolDesired,
                "/tool/desired",
                "foxglove.PoseInFrame",
                schemas::pose_in_frame(),
            ),
            c(
                Topic::JointsCommanded,
                "/joints/commanded",
                "ilc.JointPositions",
                schemas::joints(),
            ),
            c(
                Topic::JointsMeasured,
                "/joints/measured",
                "ilc.JointPositions",
                schemas::joints(),
            ),
            c(Topic::ErrorRaw, "/error/raw", "ilc.PoseError", schemas::pose_error()),
            c(
                Topic::TrialMetrics,
                "/trial/metrics",
                "ilc.TrialMetrics",
                schemas::metrics().to_string(),
            ),
            c(Topic::Log, "/log", "foxglove.Log", schemas::log()),
        ]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_the_topics_numbers_and_every_schema_is_json() {
        for (i, c) in channels().iter().enumerate() {
            assert_eq!(c.topic.id() as usize, i + 1);
            let v: serde_json::Value = serde_json::from_str(&c.schema).unwrap();
            assert_eq!(v["type"], "object", "{}", c.name);
        }
    }
}
