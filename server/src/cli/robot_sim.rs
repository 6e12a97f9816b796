//! `ilc-console robot-sim`: the simulated robot as its own process, over
//! the UDP robot link (with NatNet mocap) or as a ros2_control robot on ROS 2.

use super::anyhow_lite::Result;
use super::hardware::payload_for;
use crate::config::{ConfigSource, load_robot_from, load_simulation_from};
use crate::mocap::{Offset, UpAxis};
use crate::ros2::{Discovery, Participant, Ros2Config};
use crate::sim::remote::{NatNetStream, serve_robot};
use crate::sim::ros2::{Ros2Topics, serve_robot_ros2};
use crate::sim::{Scenario, simulate};
use ilc_formats::link::LinkKey;
use ilc_formats::natnet::Version;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Debug, Clone, clap::Args)]
pub struct RobotSimArgs {
    /// Robot config (TOML); the built-in default humanoid without it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// UDP address for the robot-link protocol.
    #[arg(long, default_value = "127.0.0.1:7400")]
    pub bind: String,
    /// Also stream the simulated mocap as NatNet from this command address.
    #[arg(long)]
    pub natnet: Option<String>,
    /// NatNet version to stream ("3.1", "4.0", "4.1") unless a unicast
    /// client asks for another one (connect bytes or `Bitstream,x.y`).
    #[arg(long, default_value = "4.1", value_parser = natnet_version)]
    pub natnet_version: Version,
    /// The tool's rigid-body name in the model definitions (streaming id 1).
    #[arg(long, default_value = "tool")]
    pub natnet_rigid_body: String,
    /// Stream in a mocap world other than the robot's base:
    /// `base_from_world` as "x,y,z,roll,pitch,yaw" (m, rad), for registration tests.
    #[arg(long, value_parser = offset)]
    pub natnet_base_from_world: Option<Offset>,
    /// The world's vertical axis ("y": Motive's default, turned as the console turns it).
    #[arg(long, value_enum, default_value = "z")]
    pub natnet_up_axis: UpAxis,
    /// The streamed rigid body relative to the tool: `body_from_tool` as "x,y,z,roll,pitch,yaw".
    #[arg(long, value_parser = offset)]
    pub natnet_body_from_tool: Option<Offset>,
    /// Also send NatNet frames to this multicast group:port.
    #[arg(long)]
    pub natnet_multicast: Option<std::net::SocketAddr>,
    /// The simulated robot's errors.
    #[arg(long, value_enum, default_value = "identified")]
    pub scenario: Scenario,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The task whose payload the simulated hand carries.
    #[arg(long, default_value = "glass")]
    pub payload_task: String,
    /// A file holding the shared HMAC-SHA256 key (hex, at least 16 bytes):
    /// only datagrams with its tag are accepted, and every datagram sent
    /// carries one. Or the environment's `ILC_LINK_KEY`.
    #[arg(long)]
    pub link_key_file: Option<PathBuf>,
    /// The key on the command line: readable by every local user in
    /// `/proc/<pid>/cmdline` (warned; use `--link-key-file` or `ILC_LINK_KEY`).
    #[arg(long)]
    pub link_key: Option<String>,
    /// Run without a key (an isolated test network only): replays are still
    /// refused, but anyone who can reach the socket can command the robot.
    #[arg(long)]
    pub insecure_no_key: bool,
    /// Be a ros2_control robot on ROS 2 (DDS) instead: both controllers'
    /// topics, `/joint_states` and a `PoseStamped` mocap topic (no UDP,
    /// no key: plain DDS, as ROS 2 without SROS2).
    #[arg(long)]
    pub ros2: bool,
    /// The DDS domain (default `ROS_DOMAIN_ID`, else 0).
    #[arg(long)]
    pub ros2_domain: Option<u16>,
    /// `localhost` (default: no packet leaves this machine) or `subnet`.
    #[arg(long, value_enum, default_value = "localhost")]
    pub ros2_discovery: Discovery,
    /// The mocap topic (`geometry_msgs/msg/PoseStamped`).
    #[arg(long, default_value = "/vrpn_mocap/tool/pose")]
    pub pose_topic: String,
}

/// "x,y,z,roll,pitch,yaw" as an offset (identity when absent).
/// `"x,y,z,roll,pitch,yaw"` (m, rad), as `--natnet-base-from-world` and
/// `--natnet-body-from-tool` take it.
fn offset(text: &str) -> std::result::Result<Offset, String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| "six numbers \"x,y,z,roll,pitch,yaw\"".to_string())?;
    if v.len() != 6 || !v.iter().all(|x| x.is_finite()) {
        return Err("six finite numbers \"x,y,z,roll,pitch,yaw\"".into());
    }
    Ok(Offset {
        xyz: [v[0], v[1], v[2]],
        rpy: [v[3], v[4], v[5]],
    })
}

/// `"3.1"`, `"4.0"`, `"4.1"`: a NatNet version.
fn natnet_version(text: &str) -> std::result::Result<Version, String> {
    Version::parse(text).ok_or_else(|| format!("`{text}` is not a NatNet version (\"3.1\", \"4.1\")"))
}

/// The link key's hex: `--link-key-file`, else `ILC_LINK_KEY`, else
/// `--link-key` (with a warning: the command line is public on the host).
fn link_key_hex(args: &RobotSimArgs) -> Result<Option<String>> {
    if let Some(path) = &args.link_key_file {
        let text = std::fs::read_to_string(path).map_err(|e| format!("--link-key-file {}: {e}", path.display()))?;
        return Ok(Some(text.trim().to_string()));
    }
    if let Ok(hex) = std::env::var("ILC_LINK_KEY")
        && !hex.trim().is_empty()
    {
        return Ok(Some(hex.trim().to_string()));
    }
    if let Some(hex) = &args.link_key {
        eprintln!(
            "warning: --link-key is readable by every local user (/proc/{}/cmdline); use --link-key-file or ILC_LINK_KEY",
            std::process::id()
        );
        return Ok(Some(hex.clone()));
    }
    Ok(None)
}

pub fn robot_sim(args: &RobotSimArgs) -> Result<()> {
    let source = ConfigSource::from_arg(args.config.as_deref());
    let robot = load_robot_from(&source)?;
    let mut sim = load_simulation_from(&source)?;
    sim.payload_kg = payload_for(&robot, &args.payload_task);
    let scenario = args.scenario;
    let (link, mocap) = simulate(&robot.model, &sim, scenario, args.seed, 1.0 / 120.0);
    if args.ros2 {
        let discovery = args.ros2_discovery;
        let participant = Participant::join(&Ros2Config {
            domain_id: args.ros2_domain,
            discovery,
            peers: Vec::new(),
        })?;
        let topics = Ros2Topics {
            pose: args.pose_topic.clone(),
            ..Ros2Topics::default()
        };
        println!(
            "robot-sim: ros2_control robot on DDS {}: {} (forward_command_controller), {} (joint_trajectory_controller), {}, mocap on {}",
            participant.describe(),
            topics.command,
            topics.trajectory,
            topics.state,
            topics.pose
        );
        let joints = robot.model.joints().iter().map(|j| j.name.clone()).collect();
        let stop = Arc::new(AtomicBool::new(false));
        serve_robot_ros2(link, mocap, &participant, joints, &topics, &|| {
            stop.load(Ordering::Relaxed)
        })?;
        return Ok(());
    }
    let natnet = match &args.natnet {
        Some(bind) => Some(NatNetStream {
            bind: bind.clone(),
            version: args.natnet_version,
            rigid_body_id: 1,
            rigid_body_name: args.natnet_rigid_body.clone(),
            multicast: args.natnet_multicast,
            markers_in_tool_m: sim.mocap.markers_in_tool_m.clone(),
            base_from_world: args
                .natnet_up_axis
                .registration(&args.natnet_base_from_world.clone().unwrap_or_default()),
            body_from_tool: args.natnet_body_from_tool.clone().unwrap_or_default().pose(),
        }),
        None => None,
    };
    println!(
        "robot-sim: robot link on udp://{}{}",
        args.bind,
        args.natnet
            .as_ref()
            .map(|n| format!(", NatNet {} on udp://{n}", args.natnet_version))
            .unwrap_or_default()
    );
    let key = match (link_key_hex(args)?, args.insecure_no_key) {
        (Some(hex), false) => Some(LinkKey::from_hex(&hex).ok_or("the link key must be hex of at least 16 bytes")?),
        (None, true) => {
            println!("robot-sim: no link key (--insecure-no-key): anyone on this network can command it");
            None
        }
        (None, false) => {
            return Err(
                "robot-sim needs a link key (--link-key-file, or ILC_LINK_KEY; hex, at least 16 bytes) or --insecure-no-key"
                    .into(),
            );
        }
        (Some(_), true) => return Err("a link key and --insecure-no-key contradict each other".into()),
    };
    let stop = Arc::new(AtomicBool::new(false));
    serve_robot(link, mocap, &args.bind, natnet, key, &|| stop.load(Ordering::Relaxed))?;
    Ok(())
}
