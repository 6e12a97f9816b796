//! Configuration files: the robot (URDF + TOML) and, later, the session,
//! link, mocap and server settings. Paths inside a config are relative to it.

mod robot;
mod server;
mod simulation;

pub use robot::{ConfigError, IkConfig, LoadedRobot, RobotConfig, ToolConfig, VelocityLimits, load_robot};
pub use server::{LinkConfig, MocapConfig, ServerConfig, TokenConfig, load_server};
pub use simulation::load_simulation;
