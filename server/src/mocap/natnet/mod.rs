//! OptiTrack Motive streaming over NatNet 3.x/4.x: the console's client.
//!
//! Unicast: the client sends NAT_CONNECT to the server's command port (with
//! the forced stream version in the connect bytes, as the SDK clients do),
//! learns the NatNet version and clock from NAT_SERVERINFO, switches the
//! stream with `Bitstream,x.y` when the server did not take the connect
//! bytes (checking its answer), receives frames on the same socket, and sends
//! NAT_KEEPALIVE every second. Multicast: frames are read from the data port
//! joined to the group. A rigid body named in Motive is found through the
//! model definitions, requested at connect and again whenever a frame says
//! the tracked models changed. The pose comes from one rigid
//! body (its tracking-valid flag respected) or from three labeled markers by
//! a least-squares fit, then `base_from_world · world_from_body · body_from_tool`.
//! Capture time = arrival − (transmit − mid-exposure) on the console clock.
//! The packets themselves are decoded by `ilc_formats::natnet`.
//!
//! - `config`: the `[server.mocap]` settings;
//! - `commands`: requests on the command channel and their answers;
//! - `receive`: the data thread, frames and model definitions to poses;
//! - `client`: connecting, the threads, the `MocapSource`.
//!
//! The counters and the state the threads share are here.

mod client;
mod commands;
mod config;
mod receive;

use std::time::{Duration, Instant};

use ilc_core::nalgebra::Vector3;

use super::source::MocapFrame;

pub use client::NatNetClient;
pub use config::NatNetConfig;

/// What the client received, counted since it connected.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NatNetCounters {
    /// Frames decoded.
    pub frames: u64,
    /// Datagrams that did not decode (dropped).
    pub malformed: u64,
    /// Frames accepted without their end-of-data tag.
    pub missing_end_tag: u64,
    /// Frames whose records were longer than the layout's (read at the declared stride).
    pub longer_records: u64,
    /// Why the last malformed datagram did not decode.
    pub last_error: Option<String>,
    /// Model definitions received (at connect, and after each change).
    pub model_definitions: u64,
    /// Datagrams from another address than the configured server's,
    /// dropped unread (anyone on the network can send to the data port).
    pub foreign: u64,
}

struct Shared {
    frames: Vec<MocapFrame>,
    counters: NatNetCounters,
    /// Arrival of the last decoded frame.
    last_arrival: Option<Instant>,
    /// Arrival of the first of the frames without a pose since the last with one.
    untracked_since: Option<Instant>,
    last_malformed: Option<Instant>,
    /// Arrivals over the last second, for the measured rate.
    recent: std::collections::VecDeque<Instant>,
    untracked: u64,
    latency_s: Option<f64>,
}

/// Silence for longer than this, in a trial, aborts it.
const SILENCE: Duration = Duration::from_millis(500);
/// Frames without the tool for longer than this abort a trial.
const UNTRACKED: Duration = Duration::from_secs(1);

enum Source {
    RigidBody(i32),
    /// A rigid body by name, and its id in the latest model definitions
    /// (`None` while the name is in none).
    Named {
        name: String,
        id: Option<i32>,
    },
    Markers {
        ids: Vec<i32>,
        body: Vec<Vector3<f64>>,
    },
}
