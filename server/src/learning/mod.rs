//! A learning session: the law, the IK and the stop rule around a sequence
//! of trials. Pure bookkeeping on top of `ilc-core`; the caller runs the
//! trials (headless here, approval-gated in the server).

mod headless;
mod session;
mod tasks;

pub use headless::{HeadlessReport, run_headless};
pub use session::{FilterSettings, PlanError, PlannedCommand, Session, SessionSettings, TrialSummary};
pub use tasks::{custom_task, load_task};
