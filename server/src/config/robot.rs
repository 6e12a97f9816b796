//! The robot config: a URDF plus everything the IK needs.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use ilc_core::ik::{Ik, IkSettings};
use ilc_core::kinematics::{ModelError, ModelSpec, RobotModel, pose_from_xyz_rpy};
use serde::Deserialize;

/// Why a config could not be loaded. Messages name the file and the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Model { path: PathBuf, source: ModelError },
    #[error("{path}: [ik] {message}")]
    Ik { path: PathBuf, message: String },
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ToolConfig {
    #[serde(default)]
    pub xyz: [f64; 3],
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// `velocity_limits`: `"none"`, `"urdf"` or one value per controlled joint.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum VelocityLimits {
    Named(String),
    Values(Vec<f64>),
}

impl Default for VelocityLimits {
    fn default() -> Self {
        VelocityLimits::Named("none".into())
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkConfig {
    pub tolerance: f64,
    pub max_iterations: u32,
    pub trust_region: f64,
    pub step_tolerance: f64,
    pub velocity_limits: VelocityLimits,
}

impl Default for IkConfig {
    fn default() -> Self {
        let d = IkSettings::default();
        IkConfig {
            tolerance: d.tolerance,
            max_iterations: d.max_iterations,
            trust_region: d.trust_region,
            step_tolerance: d.step_tolerance,
            velocity_limits: VelocityLimits::default(),
        }
    }
}

/// The robot part of a config file, as written.
#[derive(Debug, Clone, Deserialize)]
pub struct RobotConfig {
    pub urdf: PathBuf,
    pub end_effector_link: String,
    pub controlled_joints: Vec<String>,
    pub weights: Vec<f64>,
    #[serde(default)]
    pub tool: ToolConfig,
    #[serde(default)]
    pub reference: HashMap<String, f64>,
    #[serde(default)]
    pub ik: IkConfig,
}

/// A loaded robot: the model and the IK settings, ready to use.
#[derive(Debug, Clone)]
pub struct LoadedRobot {
    pub path: PathBuf,
    pub config: RobotConfig,
    pub model: RobotModel,
    pub ik: IkSettings,
}

impl LoadedRobot {
    /// A fresh IK solver for this robot.
    pub fn solver(&self) -> Ik {
        Ik::new(self.model.clone(), self.ik.clone()).expect("settings validated at load")
    }
}

/// Reads a robot config and its URDF, and builds and validates the model.
pub fn load_robot(path: &Path) -> Result<LoadedRobot, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.into(),
        source,
    })?;
    let config: RobotConfig = toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: path.into(),
        message: e.to_string(),
    })?;
    let urdf_path = path.parent().unwrap_or(Path::new(".")).join(&config.urdf);
    let urdf = std::fs::read_to_string(&urdf_path).map_err(|source| ConfigError::Read {
        path: urdf_path.clone(),
        source,
    })?;
    let spec = ModelSpec {
        controlled_joints: config.controlled_joints.clone(),
        end_effector_link: config.end_effector_link.clone(),
        link_from_tool: pose_from_xyz_rpy(config.tool.xyz, config.tool.rpy),
        weights: config.weights.clone(),
        reference: config.reference.clone(),
    };
    let model = RobotModel::from_urdf(&urdf, &spec).map_err(|source| ConfigError::Model {
        path: urdf_path,
        source,
    })?;
    let ik_err = |message: String| ConfigError::Ik {
        path: path.into(),
        message,
    };
    let velocity_limits = match &config.ik.velocity_limits {
        VelocityLimits::Named(s) if s == "none" => None,
        VelocityLimits::Named(s) if s == "urdf" => Some(
            model
                .joints()
                .iter()
                .map(|j| {
                    j.velocity_limit
                        .ok_or_else(|| ik_err(format!("joint `{}` has no URDF velocity limit", j.name)))
                })
                .collect::<Result<Vec<_>, _>>()?,
        ),
        VelocityLimits::Named(s) => {
            return Err(ik_err(format!(
                "velocity_limits must be \"none\", \"urdf\" or a list, not \"{s}\""
            )));
        }
        VelocityLimits::Values(v) => Some(v.clone()),
    };
    let ik = IkSettings {
        tolerance: config.ik.tolerance,
        max_iterations: config.ik.max_iterations,
        trust_region: config.ik.trust_region,
        step_tolerance: config.ik.step_tolerance,
        velocity_limits,
        ..IkSettings::default()
    };
    Ik::new(model.clone(), ik.clone()).map_err(|e| ik_err(e.to_string()))?;
    Ok(LoadedRobot {
        path: path.into(),
        config,
        model,
        ik,
    })
}
