//! The ilc-console application: adapters around the pure learning logic of
//! [`ilc_core`]. Each folder is one edge of the system:
//!
//! - `config`: reading robot and session configuration files.
//! - `files`: CSV formats for targets and joint commands.
//! - `robot`: the robot-link trait and its safety wrapper.
//! - `mocap`: the motion-capture trait and alignment to the command timeline.
//! - `sim`: the embedded simulated robot and motion capture (the plant).
//! - `trial`: executing one trial on a link while recording mocap.
//! - `learning`: a learning session: law + IK + trials + stop rule.
//! - `registration`: mocap registration (hand–eye) from held poses.
//! - `calibration`: kinematic calibration from recorded trials.
//! - `cli`: the `ilc-console` subcommands.

pub mod access;
pub mod calibration;
pub mod cli;
pub mod clock;
pub mod config;
pub mod console;
pub mod http;
pub mod learning;
pub mod mocap;
pub mod plots;
pub mod recording;
pub mod registration;
pub mod report;
pub mod robot;
pub mod sim;
pub mod trial;
