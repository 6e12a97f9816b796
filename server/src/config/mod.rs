//! Configuration: the robot (URDF + TOML), the simulation and the server
//! settings, from a file (paths inside it relative to it) or from the
//! default robot built into the binary.

mod error;
mod limits;
mod robot;
mod server;
mod simulation;
mod source;

pub use error::ConfigError;
pub use limits::InputLimits;
pub use robot::{IkConfig, LoadedRobot, RobotConfig, ToolConfig, VelocityLimits, load_robot, load_robot_from};
pub use server::{
    AuthConfig, LinkConfig, MocapConfig, ServerConfig, TlsConfig, TokenConfig, load_server, load_server_from,
};
pub use simulation::{load_simulation, load_simulation_from};
pub use source::{
    ConfigSource, EMBEDDED_CONFIG, EMBEDDED_CUSTOM_TASK, EMBEDDED_IK_TARGETS, EMBEDDED_URDF, create_private_dir,
    default_data_dir,
};
