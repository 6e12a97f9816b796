//! The robot config as written (TOML), and the model, IK settings and tasks
//! built from it and its URDF. Pure: the caller reads the files and names
//! them in errors.

use std::collections::HashMap;
use std::path::PathBuf;

use ilc_core::ik::{ColdSolve, Ik, IkSettings, RestartSettings};
use ilc_core::kinematics::{ModelError, ModelSpec, RobotModel, UrdfDocument, pose_from_xyz_quat, pose_from_xyz_rpy};
use ilc_core::nalgebra::Vector3;
use ilc_core::tasks::{GlassTask, LemniscateTask};
use serde::Deserialize;

/// Why a robot config does not parse or build. Messages name the key; the
/// caller adds the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotConfigError {
    #[error("{0}")]
    Parse(String),
    #[error("{0}")]
    Model(ModelError),
    #[error("{0}")]
    Ik(String),
    #[error("[tasks.{task}] {message}")]
    Task { task: String, message: String },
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
    /// The global mode for cold solves: see `ilc_core::ik::RestartSettings`.
    pub restarts: u32,
    pub restart_time_budget_ms: Option<f64>,
    pub restart_seed: u64,
    pub cold_jump_m: f64,
    pub infeasible_residual_m: f64,
    /// `"optimal"` (default) or `"feasible"`: see `ilc_core::ik::ColdSolve`.
    pub cold: ColdMode,
}

/// `[ik] cold`, as written.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum ColdMode {
    Feasible,
    #[default]
    Optimal,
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
            restarts: d.restart.restarts,
            restart_time_budget_ms: d.restart.time_budget_s.map(|s| s * 1e3),
            restart_seed: d.restart.seed,
            cold_jump_m: d.restart.cold_jump_m,
            infeasible_residual_m: d.restart.infeasible_residual_m,
            cold: ColdMode::default(),
        }
    }
}

/// Restarts beyond this are refused: each costs up to ~0.1 ms per failing
/// sample, so 10 000 bounds a failing 1201-sample plan to about a minute.
pub const MAX_RESTARTS: u32 = 10_000;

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
    #[serde(default)]
    pub tasks: TasksConfig,
}

/// `[tasks.lemniscate]`: the writing task.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LemniscateConfig {
    pub centre_xyz: [f64; 3],
    pub orientation_xyzw: [f64; 4],
    pub width_m: f64,
    pub height_m: f64,
    pub duration_s: f64,
    /// Mass carried in the hand (kg); only the simulated robot uses it.
    #[serde(default)]
    pub payload_kg: f64,
}

/// `[tasks.glass]`: the glass task.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlassConfig {
    pub start_xyz: [f64; 3],
    pub end_xyz: [f64; 3],
    pub orientation_xyzw: [f64; 4],
    pub duration_s: f64,
    /// Mass carried in the hand (kg); only the simulated robot uses it.
    #[serde(default)]
    pub payload_kg: f64,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TasksConfig {
    pub lemniscate: Option<LemniscateConfig>,
    pub glass: Option<GlassConfig>,
}

/// What a config and its URDF define.
#[derive(Debug, Clone)]
pub struct BuiltRobot {
    pub model: RobotModel,
    pub ik: IkSettings,
    pub lemniscate: Option<LemniscateTask>,
    pub glass: Option<GlassTask>,
}

/// Parses a robot config's TOML.
pub fn parse(text: &str) -> Result<RobotConfig, RobotConfigError> {
    toml::from_str(text).map_err(|e| RobotConfigError::Parse(e.to_string()))
}

/// Builds and validates the model, the IK settings and the tasks from a
/// parsed config and the text of its URDF.
pub fn build(config: &RobotConfig, urdf: &str) -> Result<BuiltRobot, RobotConfigError> {
    let document = UrdfDocument::parse(urdf).map_err(RobotConfigError::Model)?;
    build_from(config, &document)
}

/// As [`build`], from a URDF already parsed (the console parses it once).
pub fn build_from(config: &RobotConfig, urdf: &UrdfDocument) -> Result<BuiltRobot, RobotConfigError> {
    let spec = ModelSpec {
        controlled_joints: config.controlled_joints.clone(),
        end_effector_link: config.end_effector_link.clone(),
        link_from_tool: pose_from_xyz_rpy(config.tool.xyz, config.tool.rpy),
        weights: config.weights.clone(),
        reference: config.reference.clone(),
    };
    let model = RobotModel::from_document(urdf, &spec).map_err(RobotConfigError::Model)?;
    let ik_err = RobotConfigError::Ik;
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
        restart: RestartSettings {
            restarts: config.ik.restarts,
            time_budget_s: config.ik.restart_time_budget_ms.map(|ms| ms * 1e-3),
            seed: config.ik.restart_seed,
            cold_jump_m: config.ik.cold_jump_m,
            infeasible_residual_m: config.ik.infeasible_residual_m,
            cold: match config.ik.cold {
                ColdMode::Feasible => ColdSolve::Feasible,
                ColdMode::Optimal => ColdSolve::Optimal,
            },
            ..RestartSettings::default()
        },
        ..IkSettings::default()
    };
    if config.ik.restarts > MAX_RESTARTS {
        return Err(ik_err(format!(
            "restarts is {}; at most {MAX_RESTARTS} are allowed",
            config.ik.restarts
        )));
    }
    Ik::new(model.clone(), ik.clone()).map_err(|e| ik_err(e.to_string()))?;
    let task_err = |task: &str, message: String| RobotConfigError::Task {
        task: task.to_string(),
        message,
    };
    let orientation = |task: &str, xyzw: [f64; 4]| {
        pose_from_xyz_quat([0.0; 3], xyzw)
            .map(|p| p.rotation)
            .map_err(|e| task_err(task, e.to_string()))
    };
    let positive = |task: &str, key: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(task_err(task, format!("{key} must be > 0, got {v}")))
        }
    };
    let lemniscate = match &config.tasks.lemniscate {
        None => None,
        Some(c) => Some(LemniscateTask {
            centre_m: Vector3::from(c.centre_xyz),
            orientation: orientation("lemniscate", c.orientation_xyzw)?,
            width_m: positive("lemniscate", "width_m", c.width_m)?,
            height_m: positive("lemniscate", "height_m", c.height_m)?,
            duration_s: positive("lemniscate", "duration_s", c.duration_s)?,
        }),
    };
    let glass = match &config.tasks.glass {
        None => None,
        Some(c) => Some(GlassTask {
            start_m: Vector3::from(c.start_xyz),
            end_m: Vector3::from(c.end_xyz),
            orientation: orientation("glass", c.orientation_xyzw)?,
            duration_s: positive("glass", "duration_s", c.duration_s)?,
        }),
    };
    Ok(BuiltRobot {
        model,
        ik,
        lemniscate,
        glass,
    })
}
