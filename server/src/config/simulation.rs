//! The `[simulation]` section of a robot config.

use std::path::Path;

use serde::Deserialize;

use super::robot::ConfigError;
use crate::sim::SimConfig;

#[derive(Deserialize)]
struct WithSimulation {
    #[serde(default)]
    simulation: SimConfig,
}

/// Reads `[simulation]` (defaults where absent); unknown keys are refused.
pub fn load_simulation(path: &Path) -> Result<SimConfig, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.into(),
        source,
    })?;
    let parsed: WithSimulation = toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: path.into(),
        message: e.to_string(),
    })?;
    Ok(parsed.simulation)
}
