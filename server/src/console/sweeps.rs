//! The offline tuning job: learning sessions on the simulated twin over a
//! grid of settings, on worker threads at bulk priority, one sweep at a
//! time, with progress on the WebSocket, cancellable and journalled.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};

use ilc_core::ilc::{FloorTarget, StopRule};
use serde::{Deserialize, Serialize};

use super::core::{Console, lock, now_unix_s};
use super::error::ConsoleError;
use super::events::Event;
use super::journal::{Entry, EntryKind};
use super::settings::LawName;
use crate::access::Principal;
use crate::config::load_simulation_from;
use crate::learning::{SettingSummary, SweepPlan, SweepSetting, load_task, recommend, run_sweep};
use crate::sim::Scenario;

type Result<T> = std::result::Result<T, ConsoleError>;

/// Sessions one sweep from the console runs at most (settings × seeds).
pub const MAX_SERVER_SWEEP_SESSIONS: usize = 200;
const MAX_VALUES: usize = 8;
const MAX_SEEDS: u64 = 8;
const MAX_SWEEP_TRIALS: usize = 50;

/// `POST /api/sweeps`: what to try.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// A task of the robot config: `lemniscate` or `glass`.
    pub task: String,
    /// 1 or 2 laws.
    #[schema(min_items = 1, max_items = 2)]
    pub laws: Vec<LawName>,
    /// 1 to 8 values of γ (one for all axes), each in (0, 1].
    #[schema(min_items = 1, max_items = 8)]
    pub gammas: Vec<f64>,
    /// 1 to 8 filter cutoffs (Hz), each 0 (no filter) to 20.
    #[schema(min_items = 1, max_items = 8)]
    pub cutoffs_hz: Vec<f64>,
    /// Seeds 1..=N of the simulated robot per setting (1 to 8). Settings ×
    /// seeds may not pass 200 sessions.
    #[schema(minimum = 1, maximum = 8)]
    pub seeds: u64,
    /// Trial budget per session (1 to 50); default 20.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 50)]
    pub max_trials: Option<usize>,
    /// Patience per session (1 to 50); default 3.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 50)]
    pub patience: Option<usize>,
    /// A measured repeatability floor (e_norm): sessions stop at 1.5 × it,
    /// which is also the target.
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    pub floor_e_norm: Option<f64>,
    /// e_norm counted as reached; default 1.5 × floor, else 1e-4.
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    pub target_e_norm: Option<f64>,
    /// The model the learner uses (a calibrated model id); default the active one.
    #[serde(default)]
    pub model: Option<u32>,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SweepState {
    Running,
    Done,
    Cancelled,
    Failed,
}

/// One setting's row of the result.
#[derive(Debug, Clone, Serialize, PartialEq, utoipa::ToSchema)]
pub struct SweepRow {
    pub law: LawName,
    pub gamma: f64,
    pub cutoff_hz: f64,
    pub median_trials_to_target: f64,
    /// `None` when a seed never reached the target.
    pub worst_trials_to_target: Option<usize>,
    pub median_final_e_norm: f64,
    pub worst_final_e_norm: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq, utoipa::ToSchema)]
pub struct SweepView {
    pub id: u64,
    pub state: SweepState,
    pub started_by: String,
    pub started_unix_s: f64,
    pub done: usize,
    pub total: usize,
    pub request: SweepRequest,
    pub target_e_norm: f64,
    pub rows: Vec<SweepRow>,
    /// Index into `rows` of the setting to start a session with.
    pub recommended: Option<usize>,
    pub error: Option<String>,
}

pub struct SweepJob {
    view: SweepView,
    cancel: Arc<AtomicBool>,
    /// Set by the sweep thread as its very last act (after the journal entry).
    ended: Arc<(Mutex<bool>, Condvar)>,
}

fn rows(summaries: &[SettingSummary]) -> Vec<SweepRow> {
    summaries
        .iter()
        .map(|s| SweepRow {
            law: LawName::of(s.setting.law),
            gamma: s.setting.gamma,
            cutoff_hz: s.setting.cutoff_hz,
            median_trials_to_target: s.median_trials_to_target,
            worst_trials_to_target: s.worst_trials_to_target,
            median_final_e_norm: s.median_final_e_norm,
            worst_final_e_norm: s.worst_final_e_norm,
        })
        .collect()
}

fn check(req: &SweepRequest) -> Result<(Vec<SweepSetting>, StopRule, f64)> {
    let count = |field: &str, n: usize, max: usize| {
        if n == 0 || n > max {
            Err(ConsoleError::invalid(field, format!("give 1 to {max} values")))
        } else {
            Ok(())
        }
    };
    count("laws", req.laws.len(), 2)?;
    count("gammas", req.gammas.len(), MAX_VALUES)?;
    count("cutoffs_hz", req.cutoffs_hz.len(), MAX_VALUES)?;
    if let Some(g) = req.gammas.iter().find(|g| !(**g > 0.0 && **g <= 1.0)) {
        return Err(ConsoleError::invalid(
            "gammas",
            format!("each γ must be in (0, 1], got {g}"),
        ));
    }
    if let Some(c) = req.cutoffs_hz.iter().find(|c| !(**c >= 0.0 && **c <= 20.0)) {
        return Err(ConsoleError::invalid(
            "cutoffs_hz",
            format!("each cutoff must be 0 to 20 Hz, got {c}"),
        ));
    }
    if req.seeds == 0 || req.seeds > MAX_SEEDS {
        return Err(ConsoleError::invalid("seeds", format!("must be 1 to {MAX_SEEDS}")));
    }
    let max_trials = req.max_trials.unwrap_or(20);
    if max_trials == 0 || max_trials > MAX_SWEEP_TRIALS {
        return Err(ConsoleError::invalid(
            "max_trials",
            format!("must be 1 to {MAX_SWEEP_TRIALS}"),
        ));
    }
    let patience = req.patience.unwrap_or(3);
    if patience == 0 || patience > MAX_SWEEP_TRIALS {
        return Err(ConsoleError::invalid(
            "patience",
            format!("must be 1 to {MAX_SWEEP_TRIALS}"),
        ));
    }
    let positive = |field: &str, v: Option<f64>| match v {
        Some(v) if !(v.is_finite() && v > 0.0 && v < 1.0) => Err(ConsoleError::invalid(
            field,
            format!("must be an e_norm in (0, 1), got {v}"),
        )),
        _ => Ok(v),
    };
    let floor = positive("floor_e_norm", req.floor_e_norm)?.map(|e_norm| FloorTarget {
        e_norm,
        factor: FloorTarget::DEFAULT_FACTOR,
    });
    let target = positive("target_e_norm", req.target_e_norm)?
        .or(floor.map(|f| f.threshold()))
        .unwrap_or(1e-4);
    let mut settings = Vec::new();
    for law in &req.laws {
        for &gamma in &req.gammas {
            for &cutoff_hz in &req.cutoffs_hz {
                settings.push(SweepSetting {
                    law: law.kind(),
                    gamma,
                    cutoff_hz,
                });
            }
        }
    }
    let sessions = settings.len() * req.seeds as usize;
    if sessions > MAX_SERVER_SWEEP_SESSIONS {
        return Err(ConsoleError::invalid(
            "seeds",
            format!("{sessions} sessions; a sweep from the console runs at most {MAX_SERVER_SWEEP_SESSIONS}"),
        ));
    }
    let stop = StopRule {
        patience,
        max_trials,
        min_relative_improvement: 0.0,
        floor,
    };
    Ok((settings, stop, target))
}

impl Console {
    /// The sweep running or last run.
    pub fn sweep(&self) -> Result<SweepView> {
        lock(&self.sweep)
            .as_ref()
            .map(|j| j.view.clone())
            .ok_or(ConsoleError::NoSweep)
    }

    /// Starts a sweep on worker threads; refused while one runs.
    pub fn start_sweep(self: &Arc<Self>, p: &Principal, req: SweepRequest) -> Result<SweepView> {
        self.lease.require(p)?;
        let (settings, stop, target) = check(&req)?;
        if !matches!(req.task.as_str(), "lemniscate" | "glass") {
            return Err(ConsoleError::invalid("task", "a sweep runs `lemniscate` or `glass`"));
        }
        let (reference, payload) =
            load_task(&self.robot, &req.task, self.rate_hz).map_err(|e| ConsoleError::invalid("task", e))?;
        let mut sim = load_simulation_from(&self.robot.source).map_err(|e| ConsoleError::Unavailable(e.to_string()))?;
        sim.payload_kg = payload;
        let model = match req.model {
            Some(id) if self.models.get(id).is_none() => return Err(ConsoleError::NoModel(id)),
            Some(id) => self.model_for(Some(id))?,
            None => self.active_model().1,
        };
        let cancel = Arc::new(AtomicBool::new(false));
        let ended = Arc::new((Mutex::new(false), Condvar::new()));
        let view = {
            let mut slot = lock(&self.sweep);
            if slot.as_ref().is_some_and(|j| j.view.state == SweepState::Running) {
                return Err(ConsoleError::SweepRunning);
            }
            let id = slot.as_ref().map_or(1, |j| j.view.id + 1);
            let view = SweepView {
                id,
                state: SweepState::Running,
                started_by: p.name.clone(),
                started_unix_s: now_unix_s(),
                done: 0,
                total: settings.len() * req.seeds as usize,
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
            view
        };
        let entry = Entry::new(EntryKind::SweepStarted, &p.name)
            .detail(serde_json::json!({"sweep": view.id, "request": req, "sessions": view.total}));
        if let Err(e) = self.journal.append(&entry) {
            tracing::error!(error = %e, "sweep start not journalled");
        }
        self.events.publish(&Event::Sweep {
            id: view.id,
            state: SweepState::Running,
            done: 0,
            total: view.total,
        });
        let console = self.clone();
        let id = view.id;
        let seeds: Vec<u64> = (1..=req.seeds).collect();
        // Leave a core to the control thread and the server.
        let jobs = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .saturating_sub(1)
            .max(1);
        let spawned = std::thread::Builder::new().name(format!("sweep-{id}")).spawn(move || {
            // However the thread ends, whoever waits for it is told.
            struct Ended(Arc<(Mutex<bool>, Condvar)>);
            impl Drop for Ended {
                fn drop(&mut self) {
                    *self.0.0.lock().unwrap_or_else(|e| e.into_inner()) = true;
                    self.0.1.notify_all();
                }
            }
            let _ended = Ended(ended);
            crate::trial::bulk_priority();
            let plan = SweepPlan {
                plant: &console.robot,
                sim: &sim,
                scenario: Scenario::Identified,
                model: &model,
                reference: &reference,
                settings,
                seeds,
                stop,
                target_e_norm: target,
                jobs,
            };
            let progress = |done: usize, total: usize| {
                if let Some(j) = lock(&console.sweep).as_mut().filter(|j| j.view.id == id) {
                    j.view.done = done;
                }
                console.events.publish(&Event::Sweep {
                    id,
                    state: SweepState::Running,
                    done,
                    total,
                });
            };
            let result =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_sweep(&plan, &progress, &cancel)));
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
                let mut slot = lock(&console.sweep);
                let Some(j) = slot.as_mut().filter(|j| j.view.id == id) else {
                    return;
                };
                j.view.state = state;
                j.view.error = error.clone();
                j.view.rows = rows(&summaries);
                j.view.recommended = recommend(&summaries).and_then(|b| summaries.iter().position(|s| s == b));
                j.view.clone()
            };
            let entry = Entry::new(EntryKind::SweepEnded, "console").detail(serde_json::json!({
                "sweep": id, "state": state, "error": error, "recommended": view.recommended.map(|i| &view.rows[i]),
            }));
            if let Err(e) = console.journal.append(&entry) {
                tracing::error!(error = %e, "sweep end not journalled");
            }
            console.events.publish(&Event::Sweep {
                id,
                state,
                done: view.done,
                total: view.total,
            });
        });
        if let Err(e) = spawned {
            if let Some(j) = lock(&self.sweep).as_mut() {
                j.view.state = SweepState::Failed;
                j.view.error = Some(e.to_string());
            }
            return Err(ConsoleError::Unavailable(format!("cannot start the sweep: {e}")));
        }
        Ok(view)
    }

    /// On shutdown: cancels a running sweep and waits, up to `deadline`, for
    /// it to end and journal that it was cancelled. False if it did not.
    pub(super) fn stop_sweep(&self, deadline: std::time::Duration) -> bool {
        let ended = {
            let slot = lock(&self.sweep);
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

    /// Asks the running sweep to stop: sessions running finish, no new one starts.
    pub fn cancel_sweep(&self, p: &Principal) -> Result<SweepView> {
        self.lease.require(p)?;
        let slot = lock(&self.sweep);
        let job = slot.as_ref().ok_or(ConsoleError::NoSweep)?;
        job.cancel.store(true, Ordering::Relaxed);
        Ok(job.view.clone())
    }
}
