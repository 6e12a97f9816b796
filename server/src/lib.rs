//! The ilc-console application: adapters around the pure learning logic of
//! [`ilc_core`], in layers; each module imports only those below it (a test,
//! `tests/architecture.rs`, keeps it so):
//!
//! - `clock`, `error`: the shared clocks; why a console action was refused.
//! - `socket_options`: receive buffers and the multicast interface of UDP
//!   sockets.
//! - `listeners`: connection caps, shedding and timeouts for the HTTP
//!   listeners, and the process's open-file budget.
//! - `config`: robot, simulation and server configuration files.
//! - `data_folder`: the data folder made private and locked to one console.
//! - `ros2`: ROS 2 over DDS (names, messages, QoS, discovery) for the
//!   ROS 2 robot link and mocap.
//! - `robot`, `mocap`, `sim`: the robot link (and its safety wrapper), motion
//!   capture, and the simulated robot behind the same traits.
//! - `trial`: executing one trial on a link while recording mocap.
//! - `learning`: a learning session (law + IK + trials + stop rule), headless
//!   and simulated runs, the repeatability floor, the tuning sweep.
//! - `recording`: live MCAP recording, crash recovery, per-trial data files.
//! - `registration`, `calibration`: mocap registration from held poses;
//!   kinematic calibration from recorded trials.
//! - `access`: tokens, people's sign-ins, the sign-on proxy, roles,
//!   tickets, the control lease; `accounts`: people and tokens on disk.
//! - `session`: what a console session is (manifest, settings, phase,
//!   preview, views), as data and rules.
//! - `journal`: the durable record (SQLite) and its writer thread.
//! - `events`: what WebSocket viewers are told; `fanout`: a trial's live
//!   samples from the control thread's queue to the recording and viewers.
//! - `foxglove`: the live view for Foxglove (its WebSocket protocol, the
//!   channels, a trial's feed).
//! - `plots`, `report`: figures of sessions; the HTML report and ZIP bundle.
//! - `console`: the application, a front over its components.
//! - `tls`: the served certificate (reloaded on SIGHUP), self-signed ones.
//! - `http`: REST and WebSocket over the console.
//! - `cli`: the `ilc-console` subcommands.

pub mod access;
pub mod bad_setting;
pub mod calibration;
pub mod cli;
pub mod clock;
pub mod config;
pub mod console;
pub mod control;
pub mod data_folder;
pub mod error;
pub mod events;
pub mod foxglove;
pub mod http;
pub mod ids;
pub mod journal;
pub mod learning;
pub mod listeners;
pub mod mocap;
pub mod plots;
pub mod recording;
pub mod registration;
pub mod report;
pub mod robot;
pub mod ros2;
pub mod session;
pub mod sim;
pub mod socket_options;
pub mod sweep;
pub mod sync;
pub mod tls;
