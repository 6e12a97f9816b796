//! Everything the console reads from outside, as pure decoders: the NatNet
//! motion-capture packets, the robot link's datagrams, CSV files of poses
//! and custom tasks, the robot config (TOML plus URDF), and Foxglove
//! clients' WebSocket messages.
//!
//! Each decoder takes bytes or text and returns a value or an error, never
//! panics, and does no I/O, so that it can be fuzzed on its own
//! (`fuzz/`, see the README) without building the server around it.

pub mod csv;
pub mod foxglove;
pub mod link;
pub mod natnet;
pub mod robot_config;
