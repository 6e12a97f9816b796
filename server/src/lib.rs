//! The ilc-console application: adapters around the pure learning logic of
//! [`ilc_core`]. Each folder is one edge of the system:
//!
//! - `config`: reading robot and session configuration files.
//! - `files`: CSV formats for targets and joint commands.
//! - `cli`: the `ilc-console` subcommands.

pub mod cli;
pub mod config;
pub mod files;
