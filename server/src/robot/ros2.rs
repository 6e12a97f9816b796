//! The ROS 2 robot link: a ros2_control robot driven over DDS.
//!
//! - `stream`: one `std_msgs/Float64MultiArray` per control period on the
//!   command topic, as a `forward_command_controller` takes it (controlled
//!   joints in config order): the UDP link's per-period semantics.
//! - `trajectory`: the approved motion (approach, settle, trial, tail) as one
//!   `trajectory_msgs/JointTrajectory` for a `joint_trajectory_controller`,
//!   sent when its first period is due; every later period checks that the
//!   command is the planned one, so nothing moves that was not sent whole.
//!
//! Measured joints come from `sensor_msgs/JointState` (the
//! `joint_state_broadcaster`), matched by name, stamped by `header.stamp`.
//! A hold commands the last measured position (stream) or sends an empty
//! trajectory, which a `joint_trajectory_controller` takes as "stop here",
//! then that position (trajectory). Nothing is published while no
//! controller listens: the link reports it, and approval is refused.

use crate::bad_setting::BadSetting;
use std::collections::HashMap;
use std::time::{Duration, Instant};

use serde::Deserialize;

use super::link::{JointState, LinkError, LinkSecurity, LinkStats, RobotLink, RobotStatus};
use crate::ros2::msgs::{self, Float64MultiArray, Header, JointTrajectory, JointTrajectoryPoint};
use crate::ros2::{Participant, Publisher, Qos, StampClock, Subscription, TopicHealth};

/// How commands reach the controller.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Ros2Mode {
    /// Per period, to a `forward_command_controller`.
    #[default]
    Stream,
    /// The approved motion whole, to a `joint_trajectory_controller`.
    Trajectory,
}

fn default_command_topic() -> String {
    "/forward_position_controller/commands".into()
}
fn default_trajectory_topic() -> String {
    "/joint_trajectory_controller/joint_trajectory".into()
}
fn default_state_topic() -> String {
    "/joint_states".into()
}
fn default_silence_ms() -> f64 {
    100.0
}
fn default_connect_s() -> f64 {
    5.0
}

/// `[server.robot_link]` with `kind = "ros2"` (DDS settings in `[server.ros2]`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Ros2LinkConfig {
    /// `"stream"` (default) or `"trajectory"`.
    #[serde(default)]
    pub mode: Ros2Mode,
    /// Stream mode's topic (`std_msgs/msg/Float64MultiArray`).
    #[serde(default = "default_command_topic")]
    pub command_topic: String,
    /// Trajectory mode's topic (`trajectory_msgs/msg/JointTrajectory`).
    #[serde(default = "default_trajectory_topic")]
    pub trajectory_topic: String,
    /// Measured joints (`sensor_msgs/msg/JointState`), matched by name.
    #[serde(default = "default_state_topic")]
    pub state_topic: String,
    /// No joint state for this long aborts a trial (ms, 1–10000).
    #[serde(default = "default_silence_ms")]
    pub silence_timeout_ms: f64,
    /// How long `serve` waits for the first joint state (s, 0.1–120).
    #[serde(default = "default_connect_s")]
    pub connect_timeout_s: f64,
}

impl Ros2LinkConfig {
    /// The bounds above, and topic names ROS 2 accepts.
    pub fn validate(&self) -> Result<(), BadSetting> {
        for (field, topic) in [
            ("command_topic", &self.command_topic),
            ("trajectory_topic", &self.trajectory_topic),
            ("state_topic", &self.state_topic),
        ] {
            crate::ros2::dds_topic_name(topic)
                .map_err(|e| BadSetting::new(format!("[server.robot_link] {field}:"), e.to_string()))?;
        }
        if !(self.silence_timeout_ms.is_finite() && (1.0..=10_000.0).contains(&self.silence_timeout_ms)) {
            return Err(BadSetting::new(
                "[server.robot_link] silence_timeout_ms",
                format!("must be within 1–10000, got {}", self.silence_timeout_ms),
            ));
        }
        if !(self.connect_timeout_s.is_finite() && (0.1..=120.0).contains(&self.connect_timeout_s)) {
            return Err(BadSetting::new(
                "[server.robot_link] connect_timeout_s",
                format!("must be within 0.1–120, got {}", self.connect_timeout_s),
            ));
        }
        Ok(())
    }
}

/// The largest trajectory the link sends (estimated CDR size): about 10 min
/// of a 15-joint robot at 120 Hz.
pub const MAX_TRAJECTORY_BYTES: usize = 16 << 20;
/// Joint states taken per call at most (the rest wait in DDS's history).
const MAX_STATES_PER_READ: usize = 256;
/// How often the matched-subscriber count is read while streaming.
const LISTENER_CHECK: Duration = Duration::from_millis(100);
/// Trajectory mode: how far the console's periods may lag the controller's
/// clock before the trial stops (a stalled control thread).
const MAX_PERIODS_BEHIND: f64 = 3.0;
/// Names listed in a refusal at most.
const MAX_NAMES_SHOWN: usize = 20;

enum Commands {
    Stream(Publisher<Float64MultiArray>),
    Trajectory(Publisher<JointTrajectory>),
}

impl Commands {
    fn subscribers(&self) -> usize {
        match self {
            Commands::Stream(p) => p.subscribers(),
            Commands::Trajectory(p) => p.subscribers(),
        }
    }
    fn topic(&self) -> &str {
        match self {
            Commands::Stream(p) => p.topic(),
            Commands::Trajectory(p) => p.topic(),
        }
    }
    fn health(&self) -> TopicHealth {
        match self {
            Commands::Stream(p) => p.health(),
            Commands::Trajectory(p) => p.health(),
        }
    }
}

struct Latest {
    arrival: Instant,
    time_s: f64,
    positions: Vec<f64>,
}

/// The approved motion of trajectory mode, and how far it has run.
struct Plan {
    rows: Vec<Vec<f64>>,
    next: usize,
}

pub struct Ros2Link {
    joints: Vec<String>,
    period_s: f64,
    silence: Duration,
    participant: Participant,
    commands: Commands,
    states: Subscription<msgs::JointState>,
    /// Message joint names → controlled joint indices, for the last layout seen.
    layout: Option<(Vec<String>, Vec<usize>)>,
    latest: Option<Latest>,
    last_seq: u64,
    /// Commands went out since the last hold.
    streaming: bool,
    plan: Option<Plan>,
    /// When the trajectory was sent (trajectory mode, during a trial).
    trajectory_start: Option<Instant>,
    /// The last subscriber count and when it was read.
    listeners: Option<(Instant, usize)>,
    /// Joint state stamps onto the console's clock.
    stamps: StampClock,
    stats: LinkStats,
}

fn dds(e: crate::ros2::Ros2Error) -> LinkError {
    LinkError::Io(e.to_string())
}

impl Ros2Link {
    /// Opens the endpoints; `wait_connected` then waits for the robot.
    pub fn open(
        participant: &Participant,
        config: &Ros2LinkConfig,
        joints: Vec<String>,
        period_s: f64,
    ) -> Result<Ros2Link, LinkError> {
        config.validate().map_err(|e| LinkError::Io(e.to_string()))?;
        let commands = match config.mode {
            Ros2Mode::Stream => {
                Commands::Stream(Publisher::new(participant, &config.command_topic, Qos::DEFAULT).map_err(dds)?)
            }
            // Keep last 1: only the newest trajectory matters.
            Ros2Mode::Trajectory => Commands::Trajectory(
                Publisher::new(
                    participant,
                    &config.trajectory_topic,
                    Qos {
                        depth: 1,
                        ..Qos::DEFAULT
                    },
                )
                .map_err(dds)?,
            ),
        };
        // Best effort matches the broadcaster's reliable publisher too and
        // never delivers a retransmitted, older state.
        // Its history holds what arrives between two idle heartbeats.
        let states = Subscription::new(
            participant,
            &config.state_topic,
            Qos {
                depth: 64,
                ..Qos::SENSOR_DATA
            },
        )
        .map_err(dds)?;
        Ok(Ros2Link {
            joints,
            period_s,
            silence: Duration::from_secs_f64(config.silence_timeout_ms / 1e3),
            participant: participant.clone(),
            commands,
            states,
            layout: None,
            latest: None,
            last_seq: 0,
            streaming: false,
            plan: None,
            trajectory_start: None,
            listeners: None,
            stamps: StampClock::default(),
            stats: LinkStats::default(),
        })
    }

    /// Waits up to `timeout` for a joint state naming every controlled
    /// joint; refuses, naming the joint, when one is missing.
    pub fn wait_connected(&mut self, timeout: Duration) -> Result<(), LinkError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.read_states();
            if self.latest.is_some() {
                return Ok(());
            }
            if Instant::now() >= deadline {
                let h = self.states.health();
                return Err(match self.states.last_error() {
                    Some(e) if h.messages > 0 => LinkError::Io(e.to_string()),
                    _ => LinkError::Io(format!(
                        "no joint state on {} within {:.1} s ({} matched publisher(s){})",
                        self.states.topic(),
                        timeout.as_secs_f64(),
                        h.matched,
                        if h.unmatched.is_empty() {
                            String::new()
                        } else {
                            format!("; {}", h.unmatched.join("; "))
                        }
                    )),
                });
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Takes the joint states that arrived; the newest becomes `latest`.
    fn read_states(&mut self) {
        let now_s = crate::clock::now_s();
        let unix_now = crate::clock::unix_s_now();
        for m in self.states.take(MAX_STATES_PER_READ) {
            match self.positions_of(&m) {
                Ok(positions) => {
                    self.stats.states_received += 1;
                    // The stamp on the console's clock; a zero stamp (a
                    // publisher that does not fill it) counts as now.
                    let time_s = self
                        .stamps
                        .console_s(&m.header.stamp, now_s, unix_now, self.states.topic());
                    self.latest = Some(Latest {
                        arrival: self.states.last_arrival().unwrap_or_else(Instant::now),
                        time_s,
                        positions,
                    });
                }
                Err(why) => {
                    self.stats.malformed += 1;
                    self.states.refuse(why);
                }
            }
        }
    }

    /// The controlled joints' positions in config order, matched by name.
    fn positions_of(&mut self, m: &msgs::JointState) -> Result<Vec<f64>, String> {
        if m.name.len() != m.position.len() {
            return Err(format!(
                "a joint state names {} joints but has {} positions",
                m.name.len(),
                m.position.len()
            ));
        }
        let fresh = self.layout.as_ref().is_none_or(|(names, _)| *names != m.name);
        if fresh {
            let mut by_name: HashMap<&str, usize> = HashMap::with_capacity(m.name.len());
            for (i, n) in m.name.iter().enumerate() {
                if by_name.insert(n.as_str(), i).is_some() {
                    return Err(format!("joint `{n}` appears twice in {}", self.states.topic()));
                }
            }
            let mut index = Vec::with_capacity(self.joints.len());
            for j in &self.joints {
                match by_name.get(j.as_str()) {
                    Some(&i) => index.push(i),
                    None => {
                        let shown: Vec<&str> = m.name.iter().take(MAX_NAMES_SHOWN).map(String::as_str).collect();
                        let more = m.name.len().saturating_sub(MAX_NAMES_SHOWN);
                        return Err(format!(
                            "joint `{j}` is not in {} (it names: {}{})",
                            self.states.topic(),
                            shown.join(", "),
                            if more > 0 {
                                format!(" and {more} more")
                            } else {
                                String::new()
                            }
                        ));
                    }
                }
            }
            self.layout = Some((m.name.clone(), index));
        }
        let (_, index) = self.layout.as_ref().expect("set above");
        Ok(index.iter().map(|&i| m.position[i]).collect())
    }

    /// Refuses while no controller subscribes to the command topic.
    fn listening(&mut self) -> Result<(), LinkError> {
        let count = match self.listeners {
            Some((at, n)) if at.elapsed() < LISTENER_CHECK => n,
            _ => {
                let n = self.commands.subscribers();
                self.listeners = Some((Instant::now(), n));
                n
            }
        };
        if count == 0 {
            return Err(LinkError::NoListener {
                topic: self.commands.topic().to_string(),
            });
        }
        Ok(())
    }

    fn trajectory(&self, rows: &[Vec<f64>]) -> JointTrajectory {
        JointTrajectory {
            // A zero stamp: the controller starts it when it arrives, on its
            // own clock (a wall-clock stamp would start it early or late by
            // the clocks' offset).
            header: Header::default(),
            joint_names: self.joints.clone(),
            points: rows
                .iter()
                .enumerate()
                .map(|(k, q)| JointTrajectoryPoint {
                    positions: q.clone(),
                    time_from_start: msgs::Duration::from_s((k + 1) as f64 * self.period_s),
                    ..JointTrajectoryPoint::default()
                })
                .collect(),
        }
    }

    fn publish_trajectory(&mut self, t: JointTrajectory) -> Result<(), LinkError> {
        let Commands::Trajectory(p) = &mut self.commands else {
            unreachable!("trajectory mode only")
        };
        p.publish(t).map_err(dds)?;
        self.stats.commands_sent += 1;
        Ok(())
    }
}

/// The CDR size of a trajectory of `rows` × `joints` (an upper estimate).
fn trajectory_bytes(rows: usize, joints: usize) -> usize {
    rows * (joints * 8 + 4 * 4 + 8 + 8)
}

impl RobotLink for Ros2Link {
    fn joint_count(&self) -> usize {
        self.joints.len()
    }
    fn period_s(&self) -> f64 {
        self.period_s
    }
    fn send(&mut self, seq: u64, positions: &[f64]) -> Result<(), LinkError> {
        if positions.len() != self.joints.len() {
            return Err(LinkError::JointCount {
                expected: self.joints.len(),
                got: positions.len(),
            });
        }
        self.listening()?;
        match &mut self.commands {
            Commands::Stream(p) => {
                p.publish(Float64MultiArray {
                    data: positions.to_vec(),
                    ..Float64MultiArray::default()
                })
                .map_err(dds)?;
                self.stats.commands_sent += 1;
            }
            Commands::Trajectory(_) => {
                // Before a plan (the pre-motion check) the controller keeps
                // holding where it is: nothing to send.
                if let Some(plan) = &mut self.plan {
                    let Some(row) = plan.rows.get(plan.next) else {
                        return Err(LinkError::Safety("the command runs past the trajectory sent".into()));
                    };
                    if row.as_slice() != positions {
                        return Err(LinkError::Safety(format!(
                            "command {} differs from the trajectory sent to the controller",
                            plan.next
                        )));
                    }
                    let first = plan.next == 0;
                    let index = plan.next;
                    plan.next += 1;
                    if first {
                        let rows = std::mem::take(&mut plan.rows);
                        let t = self.trajectory(&rows);
                        self.plan.as_mut().expect("checked").rows = rows;
                        self.publish_trajectory(t)?;
                        self.trajectory_start = Some(Instant::now());
                    } else if let Some(start) = self.trajectory_start {
                        // The controller runs the trajectory on its clock: a
                        // console fallen behind would record commands against
                        // the wrong measurements.
                        let behind = start.elapsed().as_secs_f64() / self.period_s - index as f64;
                        if behind > MAX_PERIODS_BEHIND {
                            return Err(LinkError::Safety(format!(
                                "the console fell {behind:.1} periods behind the trajectory the controller runs"
                            )));
                        }
                    }
                }
            }
        }
        self.last_seq = seq;
        self.streaming = true;
        Ok(())
    }
    fn state(&mut self) -> Result<JointState, LinkError> {
        self.read_states();
        let Some(latest) = &self.latest else {
            return Err(LinkError::Silent {
                silent_ms: f64::INFINITY,
            });
        };
        let silent = latest.arrival.elapsed();
        if silent > self.silence {
            return Err(LinkError::Silent {
                silent_ms: silent.as_secs_f64() * 1e3,
            });
        }
        Ok(JointState {
            time_s: latest.time_s,
            command_seq: self.last_seq,
            positions: latest.positions.clone(),
            status: if self.streaming {
                RobotStatus::Tracking
            } else {
                RobotStatus::Holding
            },
        })
    }
    fn hold(&mut self) -> Result<(), LinkError> {
        self.read_states();
        self.streaming = false;
        self.plan = None;
        self.trajectory_start = None;
        // Only a fresh, finite measurement is where the robot is: a stale
        // one (the robot went silent) would send it back there.
        let held = self
            .latest
            .as_ref()
            .filter(|l| l.arrival.elapsed() <= self.silence && l.positions.iter().all(|p| p.is_finite()))
            .map(|l| l.positions.clone());
        let silent_ms = self
            .latest
            .as_ref()
            .map_or(f64::INFINITY, |l| l.arrival.elapsed().as_secs_f64() * 1e3);
        let silent = || LinkError::Silent { silent_ms };
        match &mut self.commands {
            Commands::Stream(p) => {
                let Some(q) = held else {
                    // Nothing is sent: the controller keeps the last command,
                    // at most a period from where the robot was going.
                    return Err(silent());
                };
                p.publish(Float64MultiArray {
                    data: q,
                    ..Float64MultiArray::default()
                })
                .map_err(dds)?;
                self.stats.commands_sent += 1;
            }
            Commands::Trajectory(_) => {
                // No points: the controller stops where it is.
                let stop = JointTrajectory {
                    header: Header::default(),
                    joint_names: self.joints.clone(),
                    points: Vec::new(),
                };
                self.publish_trajectory(stop)?;
                match held {
                    Some(q) => {
                        let t = self.trajectory(&[q]);
                        self.publish_trajectory(t)?;
                    }
                    None => return Err(silent()),
                }
            }
        }
        Ok(())
    }
    fn heartbeat(&mut self) -> Result<(), LinkError> {
        self.read_states();
        Ok(())
    }
    fn wants_plan(&self) -> bool {
        matches!(self.commands, Commands::Trajectory(_))
    }
    fn plan(&mut self, rows: &[Vec<f64>]) -> Result<(), LinkError> {
        if !self.wants_plan() {
            return Ok(());
        }
        let bytes = trajectory_bytes(rows.len(), self.joints.len());
        if bytes > MAX_TRAJECTORY_BYTES {
            return Err(LinkError::Safety(format!(
                "the trajectory would be {} MiB, above the link's {} MiB",
                bytes >> 20,
                MAX_TRAJECTORY_BYTES >> 20
            )));
        }
        self.plan = Some(Plan {
            rows: rows.to_vec(),
            next: 0,
        });
        Ok(())
    }
    fn readiness(&self) -> Result<(), LinkError> {
        // Discovery's view, not only the writer's match events (which DDS
        // may drop when they come faster than they are read).
        if self.commands.health().matched == 0 {
            return Err(LinkError::NoListener {
                topic: self.commands.topic().to_string(),
            });
        }
        Ok(())
    }
    fn topics(&self) -> Vec<TopicHealth> {
        vec![self.commands.health(), self.states.health()]
    }
    fn stats(&self) -> LinkStats {
        self.stats
    }
    fn security(&self) -> LinkSecurity {
        LinkSecurity::UnsecuredDds
    }
    fn describe(&self) -> String {
        let mode = match self.commands {
            Commands::Stream(_) => "stream",
            Commands::Trajectory(_) => "trajectory",
        };
        format!(
            "ros2 {mode} {} ({})",
            self.commands.topic(),
            self.participant.describe()
        )
    }
}
