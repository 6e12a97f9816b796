//! `<data>/models`: one folder per calibrated model (`c<id>/`: its config,
//! URDF, report and `model.json`), and `active.json`, the model new
//! sessions use.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{LoadedRobot, load_robot};
use crate::error::ConsoleError;
use crate::recording::write_atomic;

/// What the console says about one calibrated model.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct ModelView {
    pub id: u32,
    pub created_unix_s: f64,
    pub created_by: String,
    /// The sessions whose completed trials it was calibrated from.
    #[schema(value_type = Vec<u64>)]
    pub sessions: Vec<crate::ids::SessionId>,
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
    pub fn open(data_dir: &Path) -> Result<ModelStore, ConsoleError> {
        let root = data_dir.join("models");
        std::fs::create_dir_all(&root)
            .map_err(|e| ConsoleError::Storage(format!("cannot create {}: {e}", root.display())))?;
        Ok(ModelStore { root })
    }
    pub fn dir(&self, id: u32) -> PathBuf {
        self.root.join(format!("c{id}"))
    }
    pub fn view_path(&self, id: u32) -> PathBuf {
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

    pub fn next_id(&self) -> u32 {
        self.list().last().map_or(1, |m| m.id + 1)
    }

    pub fn active(&self) -> Option<u32> {
        let text = std::fs::read_to_string(self.root.join("active.json")).ok()?;
        serde_json::from_str::<Active>(&text).ok()?.model
    }

    pub fn set_active(&self, model: Option<u32>) -> Result<(), ConsoleError> {
        let json = serde_json::to_vec(&Active { model }).expect("serialises");
        Ok(write_atomic(&self.root.join("active.json"), &json)?)
    }
}

/// Loads a model for `robot`: it must command the same joints.
pub fn load_model(store: &ModelStore, robot: &LoadedRobot, id: u32) -> Result<LoadedRobot, ConsoleError> {
    let model = load_robot(&store.robot_toml(id)).map_err(|e| ConsoleError::Storage(format!("model {id}: {e}")))?;
    if !robot.controls_same_joints(&model) {
        return Err(ConsoleError::Calibration(format!(
            "model {id} controls other joints than the robot"
        )));
    }
    Ok(model)
}
