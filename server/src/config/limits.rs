//! `[server.limits]`: bounds on what requests may ask for.

use serde::{Deserialize, Serialize};

/// Bounds on what a request may ask for. Each one keeps a careless or hostile
/// request from taking the memory or the time of a console that owns a robot.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputLimits {
    /// Longest custom task (s). At 120 Hz, 600 s is 72 000 samples, about
    /// 60 MB of learner state; longer trials are better split.
    pub max_task_duration_s: f64,
    /// Most rows in a custom task.
    pub max_task_points: usize,
}

impl Default for InputLimits {
    fn default() -> Self {
        InputLimits {
            max_task_duration_s: 600.0,
            max_task_points: 100_000,
        }
    }
}
