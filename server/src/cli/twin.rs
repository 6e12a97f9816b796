//! The simulated robot, the learner's model and the task, as `learn`,
//! `floor` and `sweep` take them on the command line.

use std::path::PathBuf;

use super::anyhow_lite::Result;
use crate::config::{ConfigSource, LoadedRobot, load_robot_from, load_simulation_from};
use crate::learning::{CONTROL_RATE_HZ, load_task};
use crate::sim::Scenario;

#[derive(Debug, Clone, clap::Args)]
pub struct TwinArgs {
    /// Robot config (TOML) of the simulated robot, for example the
    /// `robot.toml` that `calibrate` wrote; the built-in default humanoid
    /// without it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The model the IK and the learner use (a robot config); the simulated
    /// robot still comes from `--config` and its seed. Default: the same as
    /// `--config`.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// `lemniscate`, `glass`, or a CSV of timed poses `t,x,y,z,qx,qy,qz,qw`.
    #[arg(long)]
    pub task: String,
    /// The simulated robot's errors.
    #[arg(long, value_enum, default_value = "identified")]
    pub scenario: Scenario,
}

/// What [`TwinArgs::load`] read.
pub struct SimSetup {
    pub robot: LoadedRobot,
    pub model: LoadedRobot,
    pub sim: crate::sim::SimConfig,
    pub scenario: Scenario,
    pub reference: ilc_core::tasks::Trajectory,
}

impl TwinArgs {
    /// Loads `--config` (the plant), `--model` (default: the same), the task
    /// and the scenario; `limits` (`joint=lower:upper`) apply to both.
    pub fn load(&self, limits: &[String]) -> Result<SimSetup> {
        let source = ConfigSource::from_arg(self.config.as_deref());
        let mut robot = load_robot_from(&source)?;
        apply_limits(&mut robot, limits)?;
        let mut sim = load_simulation_from(&source)?;
        let scenario = self.scenario;
        let (reference, payload_kg) = load_task(&robot, &self.task, CONTROL_RATE_HZ)?;
        sim.payload_kg = payload_kg;
        let model = match &self.model {
            Some(path) => {
                let mut m = load_robot_from(&ConfigSource::File(path.clone()))?;
                apply_limits(&mut m, limits)?;
                check_same_joints(&robot, &m)?;
                m
            }
            None => robot.clone(),
        };
        Ok(SimSetup {
            robot,
            model,
            sim,
            scenario,
            reference,
        })
    }
}

fn apply_limits(robot: &mut LoadedRobot, limits: &[String]) -> Result<()> {
    for spec in limits {
        let bad = || format!("--limit `{spec}`: expected joint=lower:upper");
        let (name, range) = spec.split_once('=').ok_or_else(bad)?;
        let (lo, hi) = range.split_once(':').ok_or_else(bad)?;
        let lo: f64 = lo.trim().parse().map_err(|_| bad())?;
        let hi: f64 = hi.trim().parse().map_err(|_| bad())?;
        let k = robot
            .model
            .joint_index(name.trim())
            .ok_or_else(|| format!("--limit: unknown joint `{name}`"))?;
        robot.model.set_limits(k, lo, hi).map_err(|e| format!("--limit: {e}"))?;
    }
    Ok(())
}

/// A model for a robot must command the same joints in the same order.
pub fn check_same_joints(robot: &LoadedRobot, model: &LoadedRobot) -> Result<()> {
    if !robot.controls_same_joints(model) {
        let names = |r: &LoadedRobot| r.model.joint_names().map(String::from).collect::<Vec<_>>();
        return Err(format!(
            "--model {} controls {:?}; the robot ({}) controls {:?}",
            model.path.display(),
            names(model),
            robot.path.display(),
            names(robot)
        )
        .into());
    }
    Ok(())
}
