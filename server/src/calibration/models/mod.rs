//! The `Models` component: calibrated models, kept under
//! `<data>/models/<id>/` (`store`), and the model new sessions' IK uses.
//!
//! A session keeps the model it was created with (its manifest names it,
//! so a restart replays it with the same IK); switching the active model
//! only changes what the next session starts from. Every calibration and
//! switch is journalled.
//!
//! Locks: `active` (a copy of an id and an `Arc`) and `writer`, held while
//! one calibration picks its id and writes its folder (on a blocking
//! thread; no reader takes it).

mod store;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

pub use store::{ModelStore, ModelView, ModelsView};

use self::store::load_model;
use crate::calibration::{CalibrationJob, load_samples, run_calibration, write_outputs};
use crate::config::LoadedRobot;
use crate::error::ConsoleError;
use crate::journal::{Entry, EntryKind, Journal};
use crate::recording::write_atomic;
use crate::sync::lock;

type Result<T> = std::result::Result<T, ConsoleError>;

/// Sessions one calibration reads at most.
pub const MAX_CALIBRATION_SESSIONS: usize = 16;
/// Trial recordings one calibration reads at most (each thinned to
/// [`CALIBRATION_SAMPLES_PER_TRIAL`]), so a calibration takes seconds.
pub const MAX_CALIBRATION_TRIALS: usize = 64;
pub const CALIBRATION_SAMPLES_PER_TRIAL: usize = 200;

pub struct Models {
    /// The robot config's own model: what `None` means.
    robot: LoadedRobot,
    store: ModelStore,
    /// The one new sessions use (`None`: the robot config's).
    active: Mutex<(Option<u32>, Arc<LoadedRobot>)>,
    writer: Mutex<()>,
    journal: Arc<Journal>,
}

impl Models {
    /// Opens `<data>/models` and loads the active model; one that cannot be
    /// loaded is reported and replaced by the config's own, never half-used.
    pub fn open(data_dir: &Path, robot: &LoadedRobot, journal: Arc<Journal>) -> Result<Models> {
        let store = ModelStore::open(data_dir)?;
        let active = match store.active() {
            None => (None, Arc::new(robot.clone())),
            Some(id) => match load_model(&store, robot, id) {
                Ok(m) => (Some(id), Arc::new(m)),
                Err(e) => {
                    tracing::error!(model = id, error = %e, "the active model cannot be loaded; new sessions use the robot config's");
                    (None, Arc::new(robot.clone()))
                }
            },
        };
        Ok(Models {
            robot: robot.clone(),
            store,
            active: Mutex::new(active),
            writer: Mutex::new(()),
            journal,
        })
    }

    pub fn view(&self) -> ModelsView {
        ModelsView {
            active: self.active().0,
            models: self.store.list(),
        }
    }

    /// The model new sessions get, with its id.
    pub fn active(&self) -> (Option<u32>, Arc<LoadedRobot>) {
        lock(&self.active).clone()
    }

    /// The IK model of a session created with `model`.
    pub fn model_for(&self, model: Option<u32>) -> Result<Arc<LoadedRobot>> {
        match model {
            None => Ok(Arc::new(self.robot.clone())),
            Some(id) if self.active().0 == Some(id) => Ok(self.active().1),
            Some(id) => load_model(&self.store, &self.robot, id).map(Arc::new),
        }
    }

    /// A model a request names: refused if it does not exist.
    pub fn existing(&self, model: Option<u32>) -> Result<Arc<LoadedRobot>> {
        match model {
            Some(id) if self.store.get(id).is_none() => Err(ConsoleError::NoModel(id)),
            Some(id) => self.model_for(Some(id)),
            None => Ok(self.active().1),
        }
    }

    /// Makes `model` (or, with `None`, the robot config's own) the one new
    /// sessions use. Sessions already created keep theirs.
    pub fn set_active(&self, by: &str, model: Option<u32>) -> Result<ModelsView> {
        let loaded = match model {
            None => Arc::new(self.robot.clone()),
            Some(id) => {
                if self.store.get(id).is_none() {
                    return Err(ConsoleError::NoModel(id));
                }
                Arc::new(load_model(&self.store, &self.robot, id)?)
            }
        };
        self.store.set_active(model)?;
        let entry = Entry::new(EntryKind::ModelChanged, by).detail(serde_json::json!({"model": model}));
        if let Err(e) = self.journal.append(&entry) {
            tracing::error!(error = %e, "model change not journalled");
        }
        *lock(&self.active) = (model, loaded);
        Ok(self.view())
    }

    /// Calibrates the robot from trial recordings (`paths`, from the
    /// completed trials of `sessions`) and keeps the result as a new model
    /// (not made active). `render` draws the report's figures.
    pub fn calibrate(
        &self,
        by: &str,
        sessions: &[crate::ids::SessionId],
        paths: &[PathBuf],
        render: &dyn Fn(&ilc_plot::Figure) -> std::result::Result<Vec<u8>, String>,
    ) -> Result<ModelView> {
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
        let recordings = load_samples(&self.robot.model, paths, CALIBRATION_SAMPLES_PER_TRIAL)?;
        let outcome = run_calibration(&self.robot.model, &recordings, &CalibrationJob::default())?;
        // One calibration at a time picks the next id and writes its folder.
        let _writing = lock(&self.writer);
        let id = self.store.next_id();
        write_outputs(&self.robot, &outcome, &self.store.dir(id), render)?;
        let c = &outcome.calibration;
        let view = ModelView {
            id,
            created_unix_s: crate::clock::unix_s_now(),
            created_by: by.to_string(),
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
        write_atomic(&self.store.view_path(id), &json)?;
        let entry = Entry::new(EntryKind::ModelCalibrated, by).detail(serde_json::to_value(&view).expect("serialises"));
        if let Err(e) = self.journal.append(&entry) {
            tracing::error!(error = %e, "calibration not journalled");
        }
        Ok(view)
    }

    /// The calibration report of model `id`.
    pub fn report(&self, id: u32) -> Result<PathBuf> {
        if self.store.get(id).is_none() {
            return Err(ConsoleError::NoModel(id));
        }
        Ok(self.store.report(id))
    }
}
