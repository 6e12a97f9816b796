//! The hardware a config names, assembled: the robot link (UDP, ROS 2 or
//! the simulator) inside its `SafeLink`, and the mocap source.

use super::anyhow_lite::Result;
use crate::clock::Pacing;
use crate::config::{ConfigSource, LinkConfig, LoadedRobot, MocapConfig, ServerConfig, load_simulation_from};
use crate::control::Hardware;
use crate::mocap::natnet::NatNetClient;
use crate::mocap::{MocapSource, Ros2Mocap};
use crate::robot::{RobotLink, Ros2Link, Ros2LinkConfig, SafeLink, SafetyLimits, UdpLink, UdpLinkOptions};
use crate::ros2::Participant;
use crate::sim::simulate;
use ilc_formats::link::LinkKey;
use std::time::Duration;

/// Safety limits around any link: joint limits, twice the URDF speeds, and
/// at most 0.25 rad between a command and the measured position.
pub fn safety_limits(robot: &LoadedRobot) -> SafetyLimits {
    let j = robot.model.joints();
    SafetyLimits {
        lower: j.iter().map(|j| j.lower).collect(),
        upper: j.iter().map(|j| j.upper).collect(),
        max_velocity: j.iter().map(|j| j.velocity_limit.map_or(3.0, |v| 2.0 * v)).collect(),
        max_step_from_measured: 0.25,
    }
}

pub(super) fn payload_for(robot: &LoadedRobot, task: &str) -> f64 {
    match task {
        "lemniscate" => robot.config.tasks.lemniscate.as_ref().map_or(0.0, |t| t.payload_kg),
        "glass" => robot.config.tasks.glass.as_ref().map_or(0.0, |t| t.payload_kg),
        _ => 0.0,
    }
}

/// Builds the hardware the config names.
pub fn build_hardware(config: &ConfigSource, robot: &LoadedRobot, server: &ServerConfig) -> Result<Hardware> {
    let period = 1.0 / server.control_rate_hz;
    match (&server.robot_link, &server.mocap) {
        (LinkConfig::Sim, MocapConfig::Sim) => {
            let mut sim = load_simulation_from(config)?;
            sim.payload_kg = payload_for(robot, "glass");
            let (link, mocap) = simulate(&robot.model, &sim, server.scenario, server.seed, period);
            Ok(Hardware {
                link: Box::new(SafeLink::new(link, safety_limits(robot))),
                mocap: Box::new(mocap),
                pacing: server.pacing,
            })
        }
        (LinkConfig::Sim, _) | (_, MocapConfig::Sim) => Err(
            "the simulated robot and simulated mocap go together; a UDP or ROS 2 robot needs NatNet or ROS 2 mocap"
                .into(),
        ),
        (link, mocap) => {
            // One DDS participant for everything ROS 2, joined only if needed.
            let mut participant = None;
            let mut dds = || -> Result<Participant> {
                if participant.is_none() {
                    participant = Some(Participant::join(&server.ros2)?);
                }
                Ok(participant.clone().expect("joined above"))
            };
            let link: Box<dyn RobotLink> = match link {
                LinkConfig::Ros2(config) => Box::new(SafeLink::new(
                    ros2_link(robot, server, config, &dds()?)?,
                    safety_limits(robot),
                )),
                _ => Box::new(SafeLink::new(udp_link(robot, server)?, safety_limits(robot))),
            };
            let mocap: Box<dyn MocapSource> = match mocap {
                MocapConfig::Ros2(config) => Box::new(Ros2Mocap::open(&dds()?, config)?),
                MocapConfig::Natnet(natnet) => Box::new(NatNetClient::connect(natnet)?),
                MocapConfig::Sim => unreachable!("matched above"),
            };
            Ok(Hardware {
                link,
                mocap,
                pacing: Pacing::Realtime,
            })
        }
    }
}

/// The configured ROS 2 link, with the robot's first joint state in.
pub fn ros2_link(
    robot: &LoadedRobot,
    server: &ServerConfig,
    config: &Ros2LinkConfig,
    participant: &Participant,
) -> Result<Ros2Link> {
    let joints = robot.model.joints().iter().map(|j| j.name.clone()).collect();
    let mut link = Ros2Link::open(participant, config, joints, 1.0 / server.control_rate_hz)?;
    link.wait_connected(Duration::from_secs_f64(config.connect_timeout_s))?;
    if let Err(e) = link.readiness() {
        tracing::warn!("{e}: approval is refused until one is");
    }
    Ok(link)
}

/// Said when a ROS 2 link is opened.
pub const DDS_NOTICE: &str = "the ROS 2 link runs on plain DDS, as ROS 2 does without SROS2: anyone on the DDS domain can command or impersonate the robot; keep the robot network isolated (docs/ros2.md)";

/// Said wherever a link without a key is opened.
pub const INSECURE_NOTICE: &str = "the robot link has no key (insecure_no_key = true): anyone on the robot network can command or impersonate the robot";

/// The configured UDP link, connected (the robot answered within 5 s).
pub fn udp_link(robot: &LoadedRobot, server: &ServerConfig) -> Result<UdpLink> {
    let LinkConfig::Udp {
        address,
        local,
        silence_timeout_ms,
        ack_periods,
        key_hex,
        ..
    } = &server.robot_link
    else {
        return Err("[server.robot_link] is not kind = \"udp\"".into());
    };
    let key = match key_hex {
        Some(hex) => {
            Some(LinkKey::from_hex(hex).ok_or("[server.robot_link] key_hex must be hex of at least 16 bytes")?)
        }
        None => {
            tracing::warn!("{INSECURE_NOTICE}");
            None
        }
    };
    let options = UdpLinkOptions {
        joints: robot.model.dof(),
        period_s: 1.0 / server.control_rate_hz,
        silence: Duration::from_secs_f64(silence_timeout_ms / 1e3),
        ack_periods: *ack_periods,
        key,
    };
    let mut link = UdpLink::connect(address, local, options)?;
    link.wait_connected(Duration::from_secs(5))
        .map_err(|e| format!("robot at {address}: {e}"))?;
    Ok(link)
}
