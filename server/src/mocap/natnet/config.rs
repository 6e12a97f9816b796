//! The `[server.mocap] kind = "natnet"` settings.

use serde::Deserialize;

use crate::mocap::placement::{Offset, Placement, UpAxis};

fn default_command_port() -> u16 {
    1510
}
fn default_data_port() -> u16 {
    1511
}
fn default_rate() -> f64 {
    120.0
}

/// `[server.mocap]` with `kind = "natnet"`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NatNetConfig {
    /// Motive's address.
    pub server: String,
    #[serde(default = "default_command_port")]
    pub command_port: u16,
    /// Multicast group (e.g. "239.255.42.99"); unicast when absent.
    #[serde(default)]
    pub multicast_group: Option<String>,
    /// The IPv4 address of the interface to join the group on (the one
    /// facing Motive); by default the system's choice. "127.0.0.1" keeps a
    /// local test on the loopback interface.
    #[serde(default)]
    pub multicast_interface: Option<String>,
    #[serde(default = "default_data_port")]
    pub data_port: u16,
    /// Force a NatNet version ("3.1", "4.1"); by default the server's.
    #[serde(default)]
    pub version: Option<String>,
    /// Take the pose from the rigid body of this name in Motive (found
    /// through the model definitions) ...
    #[serde(default)]
    pub rigid_body: Option<String>,
    /// ... or of this streaming id ...
    #[serde(default)]
    pub rigid_body_id: Option<i32>,
    /// ... or fit it to these labeled markers, at these body-frame positions (m).
    #[serde(default)]
    pub marker_ids: Option<Vec<i32>>,
    #[serde(default)]
    pub marker_positions_m: Option<Vec<[f64; 3]>>,
    /// The tool frame in the rigid-body frame.
    #[serde(default)]
    pub body_from_tool: Offset,
    /// Registration: the mocap world frame in the robot base frame.
    #[serde(default)]
    pub base_from_world: Offset,
    /// The mocap world's vertical axis. Motive's default world is Y-up; with
    /// `"y"` poses are first turned so that its Y becomes Z (+90° about X),
    /// and `base_from_world` then describes a Z-up world.
    #[serde(default)]
    pub up_axis: UpAxis,
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
}

impl NatNetConfig {
    /// Unicast from `server:command_port`, pose from rigid body `id`, no
    /// offsets, the server's own NatNet version.
    pub fn rigid_body(server: &str, command_port: u16, id: i32) -> NatNetConfig {
        NatNetConfig {
            server: server.into(),
            command_port,
            multicast_group: None,
            multicast_interface: None,
            data_port: default_data_port(),
            version: None,
            rigid_body: None,
            rigid_body_id: Some(id),
            marker_ids: None,
            marker_positions_m: None,
            body_from_tool: Offset::default(),
            base_from_world: Offset::default(),
            up_axis: UpAxis::default(),
            rate_hz: default_rate(),
        }
    }

    /// Where the tool and the mocap world sit.
    pub fn placement(&self) -> Placement {
        Placement {
            body_from_tool: self.body_from_tool.clone(),
            base_from_world: self.base_from_world.clone(),
            up_axis: self.up_axis,
        }
    }
}
