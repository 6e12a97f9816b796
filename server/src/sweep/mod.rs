//! Tuning sweeps: learning sessions on the simulated twin over a grid of
//! settings and seeds, ranked by how fast each reaches the target.
//! `engine.rs` runs a sweep (the CLI's `sweep` and the server's); the
//! `Sweeps` component (`component.rs`) runs one at a time for the console,
//! from a bounded request (`request.rs`), with progress announced.

mod component;
mod engine;
mod request;

use std::sync::Arc;

pub use component::{SweepTwin, Sweeps};
pub use engine::{
    MAX_SWEEP_SESSIONS, SeedResult, SettingSummary, SweepPlan, SweepSetting, SweepState, recommend, run_sweep,
};
pub use request::{MAX_SEEDS, MAX_SERVER_SWEEP_SESSIONS, MAX_SWEEP_TRIALS, MAX_VALUES, SweepRequest, SweepView};

/// A sweep's progress, as the console broadcasts it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SweepProgress {
    pub id: u64,
    pub state: SweepState,
    pub done: usize,
    pub total: usize,
}

/// Where progress goes (the console's event bus); never blocks.
pub type Announce = Arc<dyn Fn(SweepProgress) + Send + Sync>;
