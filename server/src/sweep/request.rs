//! What a sweep is asked and what it reports: the request with its bounds,
//! checked into the grid of settings and the stop rule, and the view.

use ilc_core::ilc::{FloorTarget, StopRule};
use serde::{Deserialize, Serialize};

use super::engine::{SettingSummary, SweepSetting, SweepState};
use crate::error::ConsoleError;
use crate::learning::defaults;
use crate::session::{BuiltinTask, LawName, json};

type Result<T> = std::result::Result<T, ConsoleError>;

/// Sessions one sweep from the console runs at most (settings × seeds).
pub const MAX_SERVER_SWEEP_SESSIONS: usize = 200;
/// γ values, cutoffs: at most this many each.
pub const MAX_VALUES: usize = 8;
pub const MAX_SEEDS: u64 = 8;
/// The largest trial budget and patience of a sweep's sessions.
pub const MAX_SWEEP_TRIALS: usize = 50;

/// `POST /api/sweeps`: what to try.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// A task of the robot config.
    pub task: BuiltinTask,
    /// 1 or 2 laws.
    #[schema(min_items = 1, max_items = 2)]
    pub laws: Vec<LawName>,
    /// 1 to 8 values of γ (one for all axes), each in (0, 1].
    #[schema(min_items = 1, max_items = 8, exclusive_minimum = 0.0, maximum = 1.0)]
    pub gammas: Vec<f64>,
    /// 1 to 8 filter cutoffs (Hz), each 0 (no filter) to 20.
    #[schema(min_items = 1, max_items = 8, minimum = 0.0, maximum = 20.0)]
    pub cutoffs_hz: Vec<f64>,
    /// Seeds 1..=N of the simulated robot per setting (1 to 8). Settings ×
    /// seeds may not pass 200 sessions.
    #[serde(deserialize_with = "json::whole")]
    #[schema(minimum = 1, maximum = 8)]
    pub seeds: u64,
    /// Trial budget per session (1 to 50); default 20.
    #[serde(default, deserialize_with = "json::integer")]
    #[schema(minimum = 1, maximum = 50)]
    pub max_trials: Option<usize>,
    /// Patience per session (1 to 50); default 3.
    #[serde(default, deserialize_with = "json::integer")]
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
    #[serde(default, deserialize_with = "json::integer")]
    pub model: Option<u32>,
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

pub fn rows(summaries: &[SettingSummary]) -> Vec<SweepRow> {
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

pub fn check(req: &SweepRequest) -> Result<(Vec<SweepSetting>, StopRule, f64)> {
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
    let max_trials = req.max_trials.unwrap_or(defaults::SWEEP_MAX_TRIALS);
    if max_trials == 0 || max_trials > MAX_SWEEP_TRIALS {
        return Err(ConsoleError::invalid(
            "max_trials",
            format!("must be 1 to {MAX_SWEEP_TRIALS}"),
        ));
    }
    let patience = req.patience.unwrap_or(defaults::PATIENCE);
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
        .unwrap_or(defaults::TARGET_E_NORM);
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
    let stop = defaults::stop_rule(patience, max_trials, floor);
    Ok((settings, stop, target))
}
