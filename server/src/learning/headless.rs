//! A whole learning session on a link and mocap, without an operator.

use super::learner::{Learner, PlanError, PlannedCommand, TrialSummary};
use crate::clock::Pacer;
use crate::control::{ExecOptions, TrialRecord, run_trial};
use crate::mocap::MocapSource;
use crate::robot::RobotLink;
use ilc_core::ilc::TrialUpdate;

pub struct HeadlessReport {
    pub stopped_because: String,
}

/// One trial as it completed: what was commanded, what happened, and what
/// the session made of it (for progress lines and recordings).
pub struct TrialDone<'a> {
    pub planned: &'a PlannedCommand,
    pub record: &'a TrialRecord,
    pub summary: &'a TrialSummary,
    /// What the learner took from it, when it was learned from.
    pub update: Option<&'a TrialUpdate>,
    /// The convergence check of the next update, on the dynamics the
    /// trials so far identify.
    pub convergence: &'a ilc_core::ilc::Convergence,
}

/// Plans, runs and learns until the stop rule fires. `on_trial` sees each
/// trial as it completes.
pub fn run_headless(
    session: &mut Learner,
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    pacer: &mut dyn Pacer,
    options: &ExecOptions,
    on_trial: &mut dyn FnMut(TrialDone<'_>),
) -> Result<HeadlessReport, PlanError> {
    loop {
        let planned = session.plan()?;
        let record = run_trial(link, mocap, &planned.joints(), options, pacer, &|| None);
        let summary = session.complete(&planned, &record, false)?.clone();
        let convergence = session.convergence();
        on_trial(TrialDone {
            planned: &planned,
            record: &record,
            summary: &summary,
            update: session.last_update(),
            convergence: &convergence,
        });
        if !record.completed() {
            return Ok(HeadlessReport {
                stopped_because: format!("trial {} aborted", planned.trial),
            });
        }
        if let Some(reason) = session.stopped() {
            return Ok(HeadlessReport {
                stopped_because: reason.as_str().into(),
            });
        }
        // Guard against a session that never learns (every trial unusable).
        if session.trials().len() >= session.settings().stop.max_trials {
            return Ok(HeadlessReport {
                stopped_because: "max_trials".into(),
            });
        }
    }
}
