//! The `Sweeps` component: the offline tuning job. Learning sessions on
//! the simulated twin over a grid of settings (`request`), on worker
//! threads at bulk priority, one sweep at a time, with progress on the
//! WebSocket, cancellable and journalled.
//!
//! Locks: `slot` (the job's view), held to copy or update it, by handlers
//! and by the sweep's thread; never while a session runs.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use super::engine::{SweepPlan, SweepState, recommend, run_sweep};
use super::request::{self, SweepRequest, SweepView};
use super::{Announce, SweepProgress};
use crate::config::{LoadedRobot, load_simulation_from};
use crate::error::ConsoleError;
use crate::journal::{Entry, EntryKind, Journal};
use crate::learning::load_task;
use crate::sim::Scenario;
use crate::sync::lock;

type Result<T> = std::result::Result<T, ConsoleError>;

struct SweepJob {
    view: SweepView,
    cancel: Arc<AtomicBool>,
    /// Set by the sweep thread as its very last act (after the journal entry).
    ended: Arc<(Mutex<bool>, Condvar)>,
}

type Slot = Arc<Mutex<Option<SweepJob>>>;

pub struct Sweeps {
    slot: Slot,
    journal: Arc<Journal>,
    announce: Announce,
}

/// What one sweep runs on: the plant (the robot config and its
/// simulation), the model its learner uses, the control rate.
pub struct SweepTwin {
    pub plant: LoadedRobot,
    pub model: Arc<LoadedRobot>,
    pub rate_hz: f64,
}

impl Sweeps {
    pub fn new(journal: Arc<Journal>, announce: Announce) -> Sweeps {
        Sweeps {
            slot: Arc::default(),
            journal,
            announce,
        }
    }

    /// The sweep running or last run.
    pub fn view(&self) -> Result<SweepView> {
        lock(&self.slot)
            .as_ref()
            .map(|j| j.view.clone())
            .ok_or(ConsoleError::NoSweep)
    }

    /// Starts a sweep on worker threads; refused while one runs.
    pub fn start(&self, by: &str, req: SweepRequest, twin: SweepTwin) -> Result<SweepView> {
        let (settings, stop, target) = request::check(&req)?;
        let (reference, payload) =
            load_task(&twin.plant, req.task.as_str(), twin.rate_hz).map_err(|e| ConsoleError::invalid("task", e))?;
        let mut sim = load_simulation_from(&twin.plant.source).map_err(|e| ConsoleError::Unavailable(e.to_string()))?;
        sim.payload_kg = payload;
        let cancel = Arc::new(AtomicBool::new(false));
        let ended = Arc::new((Mutex::new(false), Condvar::new()));
        let view = self.claim(by, &req, settings.len() * req.seeds as usize, target, &cancel, &ended)?;
        let entry = Entry::new(EntryKind::SweepStarted, by)
            .detail(serde_json::json!({"sweep": view.id, "request": req, "sessions": view.total}));
        if let Err(e) = self.journal.append(&entry) {
            tracing::error!(error = %e, "sweep start not journalled");
        }
        (self.announce)(SweepProgress {
            id: view.id,
            state: SweepState::Running,
            done: 0,
            total: view.total,
        });
        let job = Job {
            id: view.id,
            slot: self.slot.clone(),
            journal: self.journal.clone(),
            announce: self.announce.clone(),
            cancel,
            ended,
        };
        let seeds: Vec<u64> = (1..=req.seeds).collect();
        let spawned = std::thread::Builder::new()
            .name(format!("sweep-{}", view.id))
            .spawn(move || {
                let plan = SweepPlan {
                    plant: &twin.plant,
                    sim: &sim,
                    scenario: Scenario::Identified,
                    model: &twin.model,
                    reference: &reference,
                    settings,
                    seeds,
                    stop,
                    target_e_norm: target,
                    jobs: workers(),
                };
                job.run(&plan)
            });
        if let Err(e) = spawned {
            if let Some(j) = lock(&self.slot).as_mut() {
                j.view.state = SweepState::Failed;
                j.view.error = Some(e.to_string());
            }
            return Err(ConsoleError::Unavailable(format!("cannot start the sweep: {e}")));
        }
        Ok(view)
    }

    /// Takes the slot for a new sweep; refused while one runs.
    fn claim(
        &self,
        by: &str,
        req: &SweepRequest,
        total: usize,
        target: f64,
        cancel: &Arc<AtomicBool>,
        ended: &Arc<(Mutex<bool>, Condvar)>,
    ) -> Result<SweepView> {
        let mut slot = lock(&self.slot);
        if slot.as_ref().is_some_and(|j| j.view.state == SweepState::Running) {
            return Err(ConsoleError::SweepRunning);
        }
        let view = SweepView {
            id: slot.as_ref().map_or(1, |j| j.view.id + 1),
            state: SweepState::Running,
            started_by: by.to_string(),
            started_unix_s: crate::clock::unix_s_now(),
            done: 0,
            total,
            request: req.clone(),
            target_e_norm: target,
            rows: Vec::new(),
            recommended: None,
            error: None,
        };
        *slot = Some(SweepJob {
            view: view.clone(),
            cancel: cancel.clone(),
            ended: ended.clone(),
        });
        Ok(view)
    }

    /// Asks the running sweep to stop: sessions running finish, no new one starts.
    pub fn cancel(&self) -> Result<SweepView> {
        let slot = lock(&self.slot);
        let job = slot.as_ref().ok_or(ConsoleError::NoSweep)?;
        job.cancel.store(true, Ordering::Relaxed);
        Ok(job.view.clone())
    }

    /// On shutdown: cancels a running sweep and waits, up to `deadline`, for
    /// it to end and journal that it was cancelled. False if it did not.
    pub fn stop(&self, deadline: Duration) -> bool {
        let ended = {
            let slot = lock(&self.slot);
            let Some(job) = slot.as_ref().filter(|j| j.view.state == SweepState::Running) else {
                return true;
            };
            job.cancel.store(true, Ordering::Relaxed);
            job.ended.clone()
        };
        let (done, wake) = &*ended;
        let guard = done.lock().unwrap_or_else(|e| e.into_inner());
        let (guard, _) = wake
            .wait_timeout_while(guard, deadline, |ended| !*ended)
            .unwrap_or_else(|e| e.into_inner());
        *guard
    }
}

/// Leave a core to the control thread and the server.
fn workers() -> usize {
    std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .saturating_sub(1)
        .max(1)
}

/// What the sweep's own thread holds.
struct Job {
    id: u64,
    slot: Slot,
    journal: Arc<Journal>,
    announce: Announce,
    cancel: Arc<AtomicBool>,
    ended: Arc<(Mutex<bool>, Condvar)>,
}

impl Drop for Job {
    /// However the thread ends, whoever waits for it is told.
    fn drop(&mut self) {
        *lock(&self.ended.0) = true;
        self.ended.1.notify_all();
    }
}

impl Job {
    fn run(self, plan: &SweepPlan<'_>) {
        crate::control::bulk_priority();
        let progress = |done: usize, total: usize| {
            if let Some(j) = lock(&self.slot).as_mut().filter(|j| j.view.id == self.id) {
                j.view.done = done;
            }
            (self.announce)(SweepProgress {
                id: self.id,
                state: SweepState::Running,
                done,
                total,
            });
        };
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            run_sweep(plan, &progress, &self.cancel)
        }));
        let (state, error, summaries) = match result {
            Ok(Some(s)) => (SweepState::Done, None, s),
            Ok(None) => (SweepState::Cancelled, None, Vec::new()),
            Err(_) => (
                SweepState::Failed,
                Some("a sweep session panicked".to_string()),
                Vec::new(),
            ),
        };
        let view = {
            let mut slot = lock(&self.slot);
            let Some(j) = slot.as_mut().filter(|j| j.view.id == self.id) else {
                return;
            };
            j.view.state = state;
            j.view.error = error.clone();
            j.view.rows = request::rows(&summaries);
            j.view.recommended = recommend(&summaries).and_then(|b| summaries.iter().position(|s| s == b));
            j.view.clone()
        };
        let entry = Entry::new(EntryKind::SweepEnded, "console").detail(serde_json::json!({
            "sweep": self.id, "state": state, "error": error, "recommended": view.recommended.map(|i| &view.rows[i]),
        }));
        if let Err(e) = self.journal.append(&entry) {
            tracing::error!(error = %e, "sweep end not journalled");
        }
        (self.announce)(SweepProgress {
            id: self.id,
            state,
            done: view.done,
            total: view.total,
        });
    }
}
