//! A whole learning session on a link and mocap, without an operator.

use super::session::{PlanError, Session, TrialSummary};
use crate::mocap::MocapSource;
use crate::robot::RobotLink;
use crate::trial::{ExecOptions, Pacer, run_trial};

pub struct HeadlessReport {
    pub stopped_because: String,
}

/// Plans, runs and learns until the stop rule fires. `progress` sees each
/// trial as it completes.
pub fn run_headless(
    session: &mut Session,
    link: &mut dyn RobotLink,
    mocap: &mut dyn MocapSource,
    pacer: &mut dyn Pacer,
    options: &ExecOptions,
    progress: &mut dyn FnMut(&TrialSummary),
) -> Result<HeadlessReport, PlanError> {
    loop {
        let planned = session.plan()?;
        let record = run_trial(link, mocap, &planned.joints(), options, pacer, &|| None);
        let summary = session.complete(&planned, &record, false)?;
        progress(summary);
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
