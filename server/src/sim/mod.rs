//! The embedded simulated robot and motion capture: the plant.
//!
//! The simulator's truth (its kinematic errors, deflection, servo and sensor
//! errors) never leaves this module. The console sees it only through
//! [`SimLink`] (a [`crate::robot::RobotLink`]) and [`SimMocap`] (a
//! [`crate::mocap::MocapSource`]), exactly as it would see real hardware.

mod config;
mod plant;
pub mod remote;
mod world;

pub use config::{MocapSimConfig, PotMiscalibration, Scenario, SimConfig};
pub use world::{SimLink, SimMocap, simulate};
