//! Configuration files: the robot (URDF + TOML) and, later, the session,
//! link, mocap and server settings. Paths inside a config are relative to it.

mod robot;

pub use robot::{ConfigError, IkConfig, LoadedRobot, RobotConfig, ToolConfig, VelocityLimits, load_robot};
