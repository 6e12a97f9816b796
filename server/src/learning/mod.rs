//! A learning session: the law, the IK and the stop rule around a sequence
//! of trials. Pure bookkeeping on top of `ilc-core`; the caller runs the
//! trials (headless here, approval-gated in the server).

pub mod defaults;
mod floor;
mod headless;
mod session;
mod simulated;
mod sweep;
mod tasks;

pub use floor::{FloorRunError, MAX_FLOOR_REPEATS, floor_command, measure_floor};
pub use headless::{HeadlessReport, TrialDone, run_headless};
pub use session::{FilterSettings, PlanError, PlanId, PlannedCommand, Session, SessionSettings, TrialSummary};
pub use simulated::{CONTROL_RATE_HZ, SimulatedRun, run_simulated};
pub use sweep::{
    MAX_SWEEP_SESSIONS, SeedResult, SettingSummary, SweepPlan, SweepSetting, SweepState, recommend, run_sweep,
};
pub use tasks::{TaskError, custom_task, load_task};
