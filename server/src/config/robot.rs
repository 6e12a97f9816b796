//! The robot config: a URDF plus everything the IK needs.

use std::path::{Path, PathBuf};

use ilc_core::ik::{Ik, IkSettings};
use ilc_core::kinematics::RobotModel;
use ilc_core::tasks::{GlassTask, LemniscateTask};
use ilc_formats::robot_config::{self, RobotConfigError};
pub use ilc_formats::robot_config::{IkConfig, RobotConfig, ToolConfig, VelocityLimits};

use super::error::ConfigError;
use super::source::ConfigSource;

/// A loaded robot: the model, the IK settings and its tasks, ready to use.
#[derive(Debug, Clone)]
pub struct LoadedRobot {
    /// The config file, or `<built-in>/…` for the embedded default robot.
    pub path: PathBuf,
    pub source: ConfigSource,
    pub config: RobotConfig,
    pub model: RobotModel,
    pub ik: IkSettings,
    pub lemniscate: Option<LemniscateTask>,
    pub glass: Option<GlassTask>,
    /// The URDF text, as recordings carry it for Foxglove.
    pub urdf: std::sync::Arc<str>,
    /// The URDF with a stick figure for links without visuals
    /// ([`ilc_core::kinematics::display_urdf`]): what recordings give Foxglove to draw.
    pub display_urdf: std::sync::Arc<str>,
    /// Every link (not only the tool's chain), for the 3D view and `/tf`.
    pub tree: std::sync::Arc<ilc_core::kinematics::LinkTree>,
}

impl LoadedRobot {
    /// A fresh IK solver for this robot.
    pub fn solver(&self) -> Ik {
        Ik::new(self.model.clone(), self.ik.clone()).expect("settings validated at load")
    }

    /// Whether `other` commands the same joints in the same order: what a
    /// model for this robot must do.
    pub fn controls_same_joints(&self, other: &LoadedRobot) -> bool {
        self.model.joint_names().eq(other.model.joint_names())
    }
}

/// Reads a robot config file and its URDF, and builds and validates the model.
pub fn load_robot(path: &Path) -> Result<LoadedRobot, ConfigError> {
    load_robot_from(&ConfigSource::File(path.to_path_buf()))
}

/// As [`load_robot`], from a file or the built-in default robot.
pub fn load_robot_from(source: &ConfigSource) -> Result<LoadedRobot, ConfigError> {
    let path = source.path();
    let path = path.as_path();
    let text = source.text()?;
    let config = robot_config::parse(&text).map_err(|e| ConfigError::Parse {
        path: path.into(),
        message: e.to_string(),
    })?;
    let (urdf, urdf_path) = source.read_relative(&config.urdf)?;
    // Parsed once, for the model, the link tree and the display URDF.
    let document = ilc_core::kinematics::UrdfDocument::parse(&urdf).map_err(|source| ConfigError::Model {
        path: urdf_path.clone(),
        source,
    })?;
    let tree = ilc_core::kinematics::LinkTree::from_document(&document, &config.controlled_joints, &config.reference)
        .map_err(|source| ConfigError::Model {
        path: urdf_path.clone(),
        source,
    })?;
    let built = robot_config::build_from(&config, &document).map_err(|e| match e {
        RobotConfigError::Parse(message) => ConfigError::Parse {
            path: path.into(),
            message,
        },
        RobotConfigError::Model(source) => ConfigError::Model {
            path: urdf_path,
            source,
        },
        RobotConfigError::Ik(message) => ConfigError::Ik {
            path: path.into(),
            message,
        },
        e @ RobotConfigError::Task { .. } => ConfigError::Parse {
            path: path.into(),
            message: e.to_string(),
        },
    })?;
    Ok(LoadedRobot {
        path: path.into(),
        source: source.clone(),
        config,
        model: built.model,
        ik: built.ik,
        lemniscate: built.lemniscate,
        glass: built.glass,
        display_urdf: ilc_core::kinematics::display_urdf_of(&document).into(),
        urdf: urdf.into(),
        tree: tree.into(),
    })
}
