//! Offline tuning: learning sessions on the simulated robot over a grid of
//! settings and seeds, run in parallel, summarised per setting.
//!
//! Every session depends only on its setting and seed (the simulator and
//! the IK are deterministic), so results do not depend on how many threads
//! ran them or in which order.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use ilc_core::ilc::{Gain, LawKind, StopRule};

use crate::config::LoadedRobot;
use crate::learning::{FilterSettings, LearnerSettings, SimulatedRun, run_simulated};
use crate::sim::{Scenario, SimConfig};
use ilc_core::tasks::Trajectory;

/// Where a sweep job stands.
#[derive(Debug, Clone, Copy, serde::Serialize, PartialEq, Eq, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SweepState {
    Running,
    Done,
    Cancelled,
    Failed,
}

/// The most sessions one sweep runs (settings × seeds).
pub const MAX_SWEEP_SESSIONS: usize = 2000;

/// One point of the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepSetting {
    pub law: LawKind,
    /// One γ for all six axes.
    pub gamma: f64,
    /// Filter cutoff (Hz); 0 = no filter.
    pub cutoff_hz: f64,
}

/// One session's result.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedResult {
    pub seed: u64,
    /// First trial at or below the target e_norm; `None` if never.
    pub trials_to_target: Option<usize>,
    /// e_norm of the last trial run.
    pub final_e_norm: f64,
    pub best_e_norm: f64,
    pub trials: usize,
    /// Why the session ended (or why it could not run).
    pub stopped_because: String,
}

/// A setting's results over the seeds: medians and worst cases.
#[derive(Debug, Clone, PartialEq)]
pub struct SettingSummary {
    pub setting: SweepSetting,
    pub seeds: Vec<SeedResult>,
    /// Median trials to target over the seeds (a seed that never reached it counts as the budget + 1).
    pub median_trials_to_target: f64,
    pub worst_trials_to_target: Option<usize>,
    pub median_final_e_norm: f64,
    pub worst_final_e_norm: f64,
}

/// What every session shares.
pub struct SweepPlan<'a> {
    pub plant: &'a LoadedRobot,
    pub sim: &'a SimConfig,
    pub scenario: Scenario,
    pub model: &'a LoadedRobot,
    pub reference: &'a Trajectory,
    pub settings: Vec<SweepSetting>,
    pub seeds: Vec<u64>,
    pub stop: StopRule,
    /// e_norm that counts as reached.
    pub target_e_norm: f64,
    /// Worker threads (at least 1).
    pub jobs: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn run_one(plan: &SweepPlan<'_>, setting: SweepSetting, seed: u64) -> SeedResult {
    let failed = |why: String| SeedResult {
        seed,
        trials_to_target: None,
        final_e_norm: f64::NAN,
        best_e_norm: f64::NAN,
        trials: 0,
        stopped_because: why,
    };
    let gain = match Gain::uniform(setting.gamma) {
        Ok(g) => g,
        Err(e) => return failed(format!("gamma: {e}")),
    };
    let filter = FilterSettings::with_cutoff(setting.cutoff_hz);
    let run = SimulatedRun {
        plant: plan.plant,
        sim: plan.sim,
        scenario: plan.scenario,
        seed,
        model: plan.model,
        reference: plan.reference.clone(),
        settings: LearnerSettings {
            law: setting.law,
            gain,
            filter,
            stop: plan.stop,
            max_gap_fraction: crate::learning::defaults::MAX_GAP_FRACTION,
        },
    };
    match run_simulated(&run, &mut |_| {}) {
        Ok((session, report)) => {
            let e: Vec<f64> = session
                .trials()
                .iter()
                .map(|t| t.metrics.map_or(f64::NAN, |m| m.e_norm))
                .collect();
            SeedResult {
                seed,
                trials_to_target: e.iter().position(|&v| v <= plan.target_e_norm).map(|i| i + 1),
                final_e_norm: e.last().copied().unwrap_or(f64::NAN),
                best_e_norm: session.best().map_or(f64::NAN, |b| b.1),
                trials: e.len(),
                stopped_because: report.stopped_because,
            }
        }
        Err(e) => failed(e.to_string()),
    }
}

/// Runs every setting × seed on `plan.jobs` threads; `progress(done, total)`
/// is called as sessions finish; `cancel` stops handing out new sessions
/// (those running finish). Returns `None` when cancelled.
pub fn run_sweep(
    plan: &SweepPlan<'_>,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
) -> Option<Vec<SettingSummary>> {
    let work: Vec<(usize, u64)> = (0..plan.settings.len())
        .flat_map(|s| plan.seeds.iter().map(move |&seed| (s, seed)))
        .collect();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<SeedResult>>> = Mutex::new(vec![None; work.len()]);
    std::thread::scope(|scope| {
        for _ in 0..plan.jobs.max(1).min(work.len().max(1)) {
            scope.spawn(|| {
                loop {
                    if cancel.load(Ordering::Relaxed) {
                        return;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(s, seed)) = work.get(i) else { return };
                    let r = run_one(plan, plan.settings[s], seed);
                    results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1, work.len());
                }
            });
        }
    });
    if cancel.load(Ordering::Relaxed) {
        return None;
    }
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    let budget = plan.stop.max_trials;
    let summaries = plan
        .settings
        .iter()
        .enumerate()
        .map(|(s, &setting)| {
            let seeds: Vec<SeedResult> = work
                .iter()
                .zip(&results)
                .filter(|((k, _), _)| *k == s)
                .filter_map(|(_, r)| r.clone())
                .collect();
            let ttt: Vec<f64> = seeds
                .iter()
                .map(|r| r.trials_to_target.map_or(budget as f64 + 1.0, |t| t as f64))
                .collect();
            let worst_ttt = if seeds.iter().all(|r| r.trials_to_target.is_some()) {
                seeds.iter().filter_map(|r| r.trials_to_target).max()
            } else {
                None
            };
            let finals: Vec<f64> = seeds.iter().map(|r| r.final_e_norm).collect();
            SettingSummary {
                setting,
                median_trials_to_target: median(ttt),
                worst_trials_to_target: worst_ttt,
                median_final_e_norm: median(finals.clone()),
                worst_final_e_norm: finals
                    .iter()
                    .copied()
                    .fold(f64::NEG_INFINITY, |a, b| if b.is_nan() || b > a { b } else { a }),
                seeds,
            }
        })
        .collect();
    Some(summaries)
}

/// The setting to recommend: fewest median trials to target, then the
/// lowest median final e_norm, then the lowest worst case.
pub fn recommend(summaries: &[SettingSummary]) -> Option<&SettingSummary> {
    summaries
        .iter()
        .filter(|s| s.median_final_e_norm.is_finite())
        .min_by(|a, b| {
            a.median_trials_to_target
                .total_cmp(&b.median_trials_to_target)
                .then(a.median_final_e_norm.total_cmp(&b.median_final_e_norm))
                .then(a.worst_final_e_norm.total_cmp(&b.worst_final_e_norm))
        })
}
