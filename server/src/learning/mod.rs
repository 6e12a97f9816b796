//! The learner: the law, the IK and the stop rule around a sequence of
//! trials (`Learner`, in `learner.rs`). Pure bookkeeping on top of
//! `ilc-core`; the caller runs the trials (headless here, approval-gated in
//! the console's sessions, which each own one learner).

pub mod defaults;
mod floor;
mod headless;
mod learner;
mod simulated;
mod tasks;

pub use floor::{FloorRunError, MAX_FLOOR_REPEATS, floor_command, measure_floor};
pub use headless::{HeadlessReport, TrialDone, run_headless};
pub use learner::{FilterSettings, Learner, LearnerSettings, PlanError, PlanId, PlannedCommand, TrialSummary};
pub use simulated::{CONTROL_RATE_HZ, SimulatedRun, run_simulated};
pub use tasks::{TaskError, custom_task, load_task};
