//! The embedded simulated robot and motion capture: the plant.
//!
//! The simulator's truth (its kinematic errors, deflection, servo and sensor
//! errors) never leaves this module. The console sees it only through
//! [`SimLink`] (a [`crate::robot::RobotLink`]) and [`SimMocap`] (a
//! [`crate::mocap::MocapSource`]), exactly as it would see real hardware.
//! The one exception is [`hidden_joint_errors`], for tests that check what
//! calibration identified against the truth; nothing in the console calls it.

mod config;
mod plant;
pub mod remote;
pub mod ros2;
mod world;

pub use config::{MocapSimConfig, PotMiscalibration, Scenario, SimConfig};
pub use plant::JointErrors;
pub use world::{SimLink, SimMocap, simulate};

/// The joint errors a simulated robot built from the same arguments hides
/// (tests only: the console never reads the simulator's truth).
pub fn hidden_joint_errors(
    model: &ilc_core::kinematics::RobotModel,
    config: &SimConfig,
    scenario: Scenario,
    seed: u64,
) -> JointErrors {
    plant::Plant::new(model, config, scenario, seed).joint_errors()
}
