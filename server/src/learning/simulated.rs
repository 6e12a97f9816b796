//! A headless session on the simulated robot, where the plant and the
//! learner's model may come from different configs: the plant is the robot
//! as it is (its config, hidden errors and seed), the model is what the IK
//! and the learner believe (for example a calibrated one).

use super::headless::{HeadlessReport, TrialDone, run_headless};
use super::learner::{Learner, LearnerSettings, PlanError};
use crate::clock::FreeRunning;
use crate::config::LoadedRobot;
use crate::control::ExecOptions;
use crate::sim::{Scenario, SimConfig, simulate};
use ilc_core::tasks::Trajectory;

/// Control rate of the simulated link (Hz).
pub const CONTROL_RATE_HZ: f64 = 120.0;

pub struct SimulatedRun<'a> {
    /// The robot as it is.
    pub plant: &'a LoadedRobot,
    /// Its hidden errors (payload set for the task).
    pub sim: &'a SimConfig,
    pub scenario: Scenario,
    pub seed: u64,
    /// What the IK and the learner use.
    pub model: &'a LoadedRobot,
    pub reference: Trajectory,
    pub settings: LearnerSettings,
}

/// Runs the whole session, trial after trial, until its stop rule fires.
pub fn run_simulated(
    run: &SimulatedRun<'_>,
    on_trial: &mut dyn FnMut(TrialDone<'_>),
) -> Result<(Learner, HeadlessReport), PlanError> {
    let mut session = Learner::new(run.model.solver(), run.reference.clone(), run.settings.clone())?;
    let (mut link, mut mocap) = simulate(&run.plant.model, run.sim, run.scenario, run.seed, 1.0 / CONTROL_RATE_HZ);
    let report = run_headless(
        &mut session,
        &mut link,
        &mut mocap,
        &mut FreeRunning,
        &ExecOptions::default(),
        on_trial,
    )?;
    Ok((session, report))
}
