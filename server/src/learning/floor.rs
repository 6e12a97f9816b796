//! Measuring the repeatability floor on a robot: the trial-1 command
//! (IK of the reference, nothing learned) run N times unchanged.

use ilc_core::ik::Ik;
use ilc_core::ilc::{FloorError, RepeatabilityFloor, repeatability_floor, tracking_errors};
use ilc_core::tasks::Trajectory;

use super::learner::{Learner, LearnerSettings, PlanError, PlannedCommand};
use crate::clock::Pacer;
use crate::control::{ExecOptions, TrialRecord, run_trial};
use crate::mocap::MocapSource;
use crate::robot::RobotLink;

/// The most repeats one measurement runs.
pub const MAX_FLOOR_REPEATS: usize = 50;

#[derive(Debug, thiserror::Error)]
pub enum FloorRunError {
    #[error("repeats must be 2..={MAX_FLOOR_REPEATS}, got {0}")]
    Repeats(usize),
    #[error(transparent)]
    Plan(#[from] PlanError),
    #[error("repeat {repeat} did not complete: {reason}")]
    Aborted { repeat: usize, reason: String },
    #[error(transparent)]
    Floor(#[from] FloorError),
}

/// The command the floor is measured with: trial 1 of a session on `reference`.
pub fn floor_command(ik: Ik, reference: &Trajectory) -> Result<PlannedCommand, PlanError> {
    Learner::new(ik, reference.clone(), LearnerSettings::default())?.plan()
}

/// Runs `command` `repeats` times and measures the floor; `on_repeat` sees
/// each repeat as it completes (1-based).
#[allow(clippy::too_many_arguments)]
pub fn measure_floor(
    command: &PlannedCommand,
    reference: &Trajectory,
    repeats: usize,
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    pacer: &mut dyn Pacer,
    options: &ExecOptions,
    on_repeat: &mut dyn FnMut(usize, &TrialRecord),
) -> Result<RepeatabilityFloor, FloorRunError> {
    if !(2..=MAX_FLOOR_REPEATS).contains(&repeats) {
        return Err(FloorRunError::Repeats(repeats));
    }
    let joints = command.joints();
    let mut errors = Vec::with_capacity(repeats);
    for repeat in 1..=repeats {
        let record = run_trial(link, mocap, &joints, options, pacer, &|| None);
        on_repeat(repeat, &record);
        let Some(poses) = record.poses.as_ref().filter(|_| record.completed()) else {
            return Err(FloorRunError::Aborted {
                repeat,
                reason: record.outcome.reason().unwrap_or_else(|| "no motion capture".into()),
            });
        };
        let n = poses.poses.len().min(reference.len());
        let e = tracking_errors(&reference.poses[..n], &poses.poses[..n]);
        errors.push(
            e.into_iter()
                .zip(&poses.gap)
                .map(|(e, &gap)| (!gap).then_some(e))
                .collect(),
        );
    }
    Ok(repeatability_floor(&errors)?)
}
