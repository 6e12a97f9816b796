//! Calibrated models: calibrations from chosen sessions' recordings, kept
//! under `<data>/models/<id>/`, and the model new sessions' IK uses.
//!
//! A session keeps the model it was created with (its manifest names it,
//! so a restart replays it with the same IK); switching the active model
//! only changes what the next session starts from. Every calibration and
//! switch is journalled.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::core::Console;
use super::error::ConsoleError;
use super::journal::{Entry, EntryKind};
use super::manifest::Outcome;
use crate::access::Principal;
use crate::calibration::{CalibrationJob, load_samples, run_calibration, write_outputs};
use crate::config::{LoadedRobot, load_robot};
use crate::recording::write_atomic;

type Result<T> = std::result::Result<T, ConsoleError>;

/// Sessions one calibration reads at most.
pub const MAX_CALIBRATION_SESSIONS: usize = 16;
/// Trial recordings one calibration reads at most (each thinned to
/// [`CALIBRATION_SAMPLES_PER_TRIAL`]), so a calibration takes seconds.
pub const MAX_CALIBRATION_TRIALS: usize = 64;
pub const CALIBRATION_SAMPLES_PER_TRIAL: usize = 200;

/// What the console says about one calibrated model.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct ModelView {
    pub id: u32,
    pub created_unix_s: f64,
    pub created_by: String,
    /// The sessions whose completed trials it was calibrated from.
    pub sessions: Vec<u64>,
    pub trials: usize,
    pub parameters: usize,
    pub identified: usize,
    pub condition_number: f64,
    /// rms tool position residual (m) on the held-out trials, nominal and calibrated.
    pub held_out_before_m: Option<f64>,
    pub held_out_after_m: Option<f64>,
    pub fit_before_m: f64,
    pub fit_after_m: f64,
}

/// The models kept and the one new sessions use (`None`: the robot config's own).
#[derive(Debug, Clone, Serialize, PartialEq, utoipa::ToSchema)]
pub struct ModelsView {
    pub active: Option<u32>,
    pub models: Vec<ModelView>,
}

/// `<data>/models`: one folder per calibration, and `active.json`.
#[derive(Debug, Clone)]
pub struct ModelStore {
    root: PathBuf,
}

#[derive(Serialize, Deserialize)]
struct Active {
    model: Option<u32>,
}

impl ModelStore {
    pub fn open(data_dir: &Path) -> std::result::Result<ModelStore, String> {
        let root = data_dir.join("models");
        std::fs::create_dir_all(&root).map_err(|e| format!("cannot create {}: {e}", root.display()))?;
        Ok(ModelStore { root })
    }
    pub fn dir(&self, id: u32) -> PathBuf {
        self.root.join(format!("c{id}"))
    }
    fn view_path(&self, id: u32) -> PathBuf {
        self.dir(id).join("model.json")
    }
    pub fn report(&self, id: u32) -> PathBuf {
        self.dir(id).join("calibration.html")
    }
    pub fn robot_toml(&self, id: u32) -> PathBuf {
        self.dir(id).join("robot.toml")
    }

    /// Every model with a readable `model.json`, by id.
    pub fn list(&self) -> Vec<ModelView> {
        let Ok(entries) = std::fs::read_dir(&self.root) else {
            return Vec::new();
        };
        let mut out: Vec<ModelView> = entries
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str()?.strip_prefix('c')?.parse::<u32>().ok())
            .filter_map(|id| {
                let text = std::fs::read_to_string(self.view_path(id)).ok()?;
                serde_json::from_str(&text).ok()
            })
            .collect();
        out.sort_by_key(|m| m.id);
        out
    }

    pub fn get(&self, id: u32) -> Option<ModelView> {
        let text = std::fs::read_to_string(self.view_path(id)).ok()?;
        serde_json::from_str(&text).ok()
    }

    fn next_id(&self) -> u32 {
        self.list().last().map_or(1, |m| m.id + 1)
    }

    pub fn active(&self) -> Option<u32> {
        let text = std::fs::read_to_string(self.root.join("active.json")).ok()?;
        serde_json::from_str::<Active>(&text).ok()?.model
    }

    fn set_active(&self, model: Option<u32>) -> std::result::Result<(), String> {
        let json = serde_json::to_vec(&Active { model }).expect("serialises");
        write_atomic(&self.root.join("active.json"), &json).map_err(|e| e.to_string())
    }
}

/// Loads a model for `robot`: it must command the same joints.
pub(super) fn load_model(store: &ModelStore, robot: &LoadedRobot, id: u32) -> Result<LoadedRobot> {
    let model = load_robot(&store.robot_toml(id)).map_err(|e| ConsoleError::Storage(format!("model {id}: {e}")))?;
    if !robot.controls_same_joints(&model) {
        return Err(ConsoleError::Calibration(format!(
            "model {id} controls other joints than the robot"
        )));
    }
    Ok(model)
}

impl Console {
    pub fn models(&self) -> ModelsView {
        ModelsView {
            active: self.active_model().0,
            models: self.models.list(),
        }
    }

    /// The model new sessions get, with its id.
    pub(super) fn active_model(&self) -> (Option<u32>, Arc<LoadedRobot>) {
        super::core::lock(&self.active_model).clone()
    }

    /// The IK model of a session created with `model`.
    pub(super) fn model_for(&self, model: Option<u32>) -> Result<Arc<LoadedRobot>> {
        match model {
            None => Ok(Arc::new(self.robot.clone())),
            Some(id) if self.active_model().0 == Some(id) => Ok(self.active_model().1),
            Some(id) => load_model(&self.models, &self.robot, id).map(Arc::new),
        }
    }

    /// Makes `model` (or, with `None`, the robot config's own) the one new
    /// sessions use. Sessions already created keep theirs.
    pub fn set_active_model(&self, p: &Principal, model: Option<u32>) -> Result<ModelsView> {
        self.lease.require(p)?;
        let loaded = match model {
            None => Arc::new(self.robot.clone()),
            Some(id) => {
                if self.models.get(id).is_none() {
                    return Err(ConsoleError::NoModel(id));
                }
                Arc::new(load_model(&self.models, &self.robot, id)?)
            }
        };
        self.models.set_active(model).map_err(ConsoleError::Storage)?;
        let entry = Entry::new(EntryKind::ModelChanged, &p.name).detail(serde_json::json!({"model": model}));
        if let Err(e) = self.journal.append(&entry) {
            tracing::error!(error = %e, "model change not journalled");
        }
        *super::core::lock(&self.active_model) = (model, loaded);
        Ok(self.models())
    }

    /// Calibrates the robot from the completed trials of `sessions` and
    /// keeps the result as a new model (not made active).
    pub fn calibrate_sessions(&self, p: &Principal, sessions: &[u64]) -> Result<ModelView> {
        self.lease.require(p)?;
        if sessions.is_empty() || sessions.len() > MAX_CALIBRATION_SESSIONS {
            return Err(ConsoleError::invalid(
                "sessions",
                format!("name 1 to {MAX_CALIBRATION_SESSIONS} sessions"),
            ));
        }
        let mut paths = Vec::new();
        for &id in sessions {
            let view = self.session(id)?;
            for t in view.trials.iter().filter(|t| t.outcome == Outcome::Completed) {
                let path = self.store.trial_mcap(id, t.trial);
                if path.is_file() {
                    paths.push(path);
                }
            }
        }
        if paths.is_empty() {
            return Err(ConsoleError::Calibration(
                "the sessions named have no completed, recorded trials".into(),
            ));
        }
        if paths.len() > MAX_CALIBRATION_TRIALS {
            return Err(ConsoleError::invalid(
                "sessions",
                format!(
                    "{} recorded trials; a calibration reads at most {MAX_CALIBRATION_TRIALS}",
                    paths.len()
                ),
            ));
        }
        let recordings = load_samples(&self.robot.model, &paths, CALIBRATION_SAMPLES_PER_TRIAL)
            .map_err(ConsoleError::Calibration)?;
        let outcome = run_calibration(&self.robot.model, &recordings, &CalibrationJob::default())
            .map_err(ConsoleError::Calibration)?;
        // One calibration at a time picks the next id and writes its folder.
        let _writing = super::core::lock(&self.model_writer);
        let id = self.models.next_id();
        let dir = self.models.dir(id);
        let render = |fig: &ilc_plot::Figure| self.render_png(fig).map_err(|e| e.to_string());
        write_outputs(&self.robot, &outcome, &dir, &render).map_err(ConsoleError::Storage)?;
        let c = &outcome.calibration;
        let view = ModelView {
            id,
            created_unix_s: super::core::now_unix_s(),
            created_by: p.name.clone(),
            sessions: sessions.to_vec(),
            trials: paths.len(),
            parameters: c.estimates.len(),
            identified: c.rank,
            condition_number: c.condition,
            held_out_before_m: outcome.held_out_before.map(|s| s.rms_position_m),
            held_out_after_m: outcome.held_out_after.map(|s| s.rms_position_m),
            fit_before_m: c.before.rms_position_m,
            fit_after_m: c.after.rms_position_m,
        };
        let json = serde_json::to_vec_pretty(&view).expect("serialises");
        write_atomic(&self.models.view_path(id), &json).map_err(|e| ConsoleError::Storage(e.to_string()))?;
        let entry =
            Entry::new(EntryKind::ModelCalibrated, &p.name).detail(serde_json::to_value(&view).expect("serialises"));
        if let Err(e) = self.journal.append(&entry) {
            tracing::error!(error = %e, "calibration not journalled");
        }
        Ok(view)
    }

    /// The calibration report of model `id`.
    pub fn model_report(&self, id: u32) -> Result<PathBuf> {
        if self.models.get(id).is_none() {
            return Err(ConsoleError::NoModel(id));
        }
        Ok(self.models.report(id))
    }
}
