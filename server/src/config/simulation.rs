//! The `[simulation]` section of a robot config.

use std::path::Path;

use serde::Deserialize;

use super::error::ConfigError;
use super::source::ConfigSource;
use crate::sim::SimConfig;

#[derive(Deserialize)]
struct WithSimulation {
    #[serde(default)]
    simulation: SimConfig,
}

/// Reads `[simulation]` (defaults where absent); unknown keys are refused.
pub fn load_simulation(path: &Path) -> Result<SimConfig, ConfigError> {
    load_simulation_from(&ConfigSource::File(path.to_path_buf()))
}

/// As [`load_simulation`], from a file or the built-in default robot.
pub fn load_simulation_from(source: &ConfigSource) -> Result<SimConfig, ConfigError> {
    let text = source.text()?;
    let parsed: WithSimulation = toml::from_str(&text).map_err(|e| ConfigError::Parse {
        path: source.path(),
        message: e.to_string(),
    })?;
    Ok(parsed.simulation)
}
