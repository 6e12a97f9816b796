//! `ilc-console robot-sim --ros2`: the simulated robot as a ros2_control
//! robot on DDS. It plays a `forward_command_controller` (per-period
//! commands), a `joint_trajectory_controller` (a whole trajectory; an empty
//! one stops it where it is), the `joint_state_broadcaster` and a
//! `vrpn_mocap`-style pose publisher, with the topics, types and QoS those
//! nodes use. Like the controllers, it keeps tracking the last command it
//! got: stopping is the console's job.

use std::time::Instant;

use super::world::{SimLink, SimMocap};
use crate::clock::{Pacer, RealTime};
use crate::mocap::MocapSource;
use crate::robot::RobotLink;
use crate::ros2::msgs::{self, Float64MultiArray, Header, JointState, JointTrajectory, PoseStamped};
use crate::ros2::{Participant, Publisher, Qos, Ros2Error, Subscription};

/// The topics robot-sim serves.
#[derive(Debug, Clone)]
pub struct Ros2Topics {
    pub command: String,
    pub trajectory: String,
    pub state: String,
    pub pose: String,
}

impl Default for Ros2Topics {
    fn default() -> Self {
        Ros2Topics {
            command: "/forward_position_controller/commands".into(),
            trajectory: "/joint_trajectory_controller/joint_trajectory".into(),
            state: "/joint_states".into(),
            pose: "/vrpn_mocap/tool/pose".into(),
        }
    }
}

/// What the simulated controller is following.
enum Target {
    Hold,
    Position(Vec<f64>),
    /// Points as (time from start (s), positions in config order).
    Trajectory {
        start: Instant,
        points: Vec<(f64, Vec<f64>)>,
    },
}

/// A trajectory's points in config order; `None` when a joint is missing.
fn reorder(t: &JointTrajectory, joints: &[String]) -> Option<Vec<(f64, Vec<f64>)>> {
    let index: Option<Vec<usize>> = joints
        .iter()
        .map(|j| t.joint_names.iter().position(|n| n == j))
        .collect();
    let index = index?;
    t.points
        .iter()
        .map(|p| {
            let q: Option<Vec<f64>> = index.iter().map(|&i| p.positions.get(i).copied()).collect();
            q.map(|q| (p.time_from_start.s(), q))
        })
        .collect()
}

fn stamp_at(unix_s: f64) -> Header {
    Header {
        stamp: msgs::Time::from_unix_s(unix_s),
        frame_id: String::new(),
    }
}

/// Runs the simulated robot on ROS 2 in real time until `stop` returns true.
pub fn serve_robot_ros2(
    mut link: SimLink,
    mut mocap: SimMocap,
    participant: &Participant,
    joints: Vec<String>,
    topics: &Ros2Topics,
    stop: &dyn Fn() -> bool,
) -> Result<(), Ros2Error> {
    let mut commands = Subscription::<Float64MultiArray>::new(participant, &topics.command, Qos::DEFAULT)?;
    let mut trajectories = Subscription::<JointTrajectory>::new(participant, &topics.trajectory, Qos::DEFAULT)?;
    let mut states = Publisher::<JointState>::new(participant, &topics.state, Qos::DEFAULT)?;
    let mut poses = Publisher::<PoseStamped>::new(participant, &topics.pose, Qos::SENSOR_DATA)?;
    let period = link.period_s();
    let mut pacer = RealTime::new();
    let mut target = Target::Hold;
    let mut seq = 0;
    while !stop() {
        pacer.wait_period(period);
        for m in commands.take(64) {
            if m.data.len() == joints.len() {
                target = Target::Position(m.data);
            } else {
                commands.refuse(format!("{} values for {} joints", m.data.len(), joints.len()));
            }
        }
        for t in trajectories.take(8) {
            target = match reorder(&t, &joints) {
                // No points: stop where you are.
                Some(points) if points.is_empty() => Target::Hold,
                Some(points) => Target::Trajectory {
                    start: Instant::now(),
                    points,
                },
                None => {
                    trajectories.refuse("a trajectory without every controlled joint".into());
                    continue;
                }
            };
            if matches!(target, Target::Hold) {
                let _ = link.hold();
            }
        }
        let q = match &target {
            Target::Hold => None,
            Target::Position(q) => Some(q.clone()),
            Target::Trajectory { start, points } => {
                let t = start.elapsed().as_secs_f64();
                let i = points.partition_point(|(at, _)| *at < t).min(points.len() - 1);
                Some(points[i].1.clone())
            }
        };
        match q {
            Some(q) => {
                seq += 1;
                let _ = link.send(seq, &q);
            }
            None => mocap.wait(period),
        }
        let state = link.state().expect("the simulator always has a state");
        let unix_now = crate::clock::unix_s_now();
        states.publish(JointState {
            header: stamp_at(unix_now),
            name: joints.clone(),
            position: state.positions,
            ..JointState::default()
        })?;
        if let Ok(frames) = mocap.poll() {
            for f in frames {
                let Some(p) = f.pose else { continue };
                let (t, r) = (p.translation.vector, p.rotation);
                poses.publish(PoseStamped {
                    // Captured this long before the state's instant.
                    header: stamp_at(unix_now - (state.time_s - f.capture_time_s)),
                    pose: msgs::Pose {
                        position: msgs::Point { x: t.x, y: t.y, z: t.z },
                        orientation: msgs::Quaternion {
                            x: r.i,
                            y: r.j,
                            z: r.k,
                            w: r.w,
                        },
                    },
                })?;
            }
        }
    }
    Ok(())
}
