//! What clients send about settings: the request to create a session and
//! the patch between trials, parsed into the typed values of `settings`.

use ilc_core::ilc::{Gain, GainError};
use serde::{Deserialize, Serialize};

use super::json;
use super::settings::{AutoApprove, FloorSpec, Gamma, LawName, SettingChange, SettingsSpec};
use crate::config::InputLimits;
use crate::error::ConsoleError;
use crate::learning::{FilterSettings, defaults};

type Result<T> = std::result::Result<T, ConsoleError>;

/// A request to start a session. Bounds are in the OpenAPI document; a
/// cutoff is also checked against the task's duration (at least one cycle
/// per trial), which only the server knows.
#[derive(Debug, Clone, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    /// A task of the robot config, or `custom` with `points`.
    #[schema(example = "glass")]
    pub task: TaskName,
    /// Custom task rows `[t, x, y, z, qx, qy, qz, qw]`: times in seconds,
    /// increasing, spanning at most `max_task_duration_s` (default 600 s),
    /// at most `max_task_points` rows (default 100 000); unit quaternions.
    #[serde(default)]
    #[schema(min_items = 2, max_items = 100_000, value_type = Option<Vec<TaskRow>>)]
    pub points: Option<Vec<[f64; 8]>>,
    #[serde(default)]
    pub law: Option<LawName>,
    #[serde(default)]
    pub gamma: Option<GammaInput>,
    /// Zero-phase Butterworth cutoff (Hz): above one cycle per trial, below Nyquist (60 Hz at 120 Hz).
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 60.0)]
    pub filter_cutoff_hz: Option<f64>,
    #[serde(default)]
    pub filter_enabled: Option<bool>,
    /// Trials without improvement before the session stops.
    #[serde(default, deserialize_with = "json::integer")]
    #[schema(minimum = 1, maximum = 1000)]
    pub patience: Option<usize>,
    /// The trial budget.
    #[serde(default, deserialize_with = "json::integer")]
    #[schema(minimum = 1, maximum = 1000)]
    pub max_trials: Option<usize>,
    #[serde(default)]
    pub auto_approve: Option<AutoApprove>,
    /// Stop at a measured repeatability floor (see `ilc-console floor`).
    #[serde(default)]
    pub floor: Option<FloorSpec>,
}

/// A task of the robot config (what a sweep runs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum BuiltinTask {
    Lemniscate,
    Glass,
}

impl BuiltinTask {
    pub fn as_str(self) -> &'static str {
        match self {
            BuiltinTask::Lemniscate => "lemniscate",
            BuiltinTask::Glass => "glass",
        }
    }
}

/// Which reference a session learns: a task of the robot config or a custom one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case", try_from = "String")]
pub enum TaskName {
    Lemniscate,
    Glass,
    Custom,
}

/// Parsed from a string, so a number or an unknown name is a 422 naming the choices.
impl TryFrom<String> for TaskName {
    type Error = String;
    fn try_from(name: String) -> std::result::Result<TaskName, String> {
        match name.as_str() {
            "lemniscate" => Ok(TaskName::Lemniscate),
            "glass" => Ok(TaskName::Glass),
            "custom" => Ok(TaskName::Custom),
            other => Err(format!("must be `lemniscate`, `glass` or `custom`, not `{other}`")),
        }
    }
}

impl TaskName {
    pub fn as_str(self) -> &'static str {
        match self {
            TaskName::Lemniscate => "lemniscate",
            TaskName::Glass => "glass",
            TaskName::Custom => "custom",
        }
    }
}

/// Γ: one gain for all six axes (Γ = γI), or six (x, y, z, rx, ry, rz),
/// each in (0, 1].
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum GammaInput {
    One(f64),
    Six(Vec<f64>),
}

/// The schema the derive cannot say: a number or exactly six, each in (0, 1].
impl utoipa::PartialSchema for GammaInput {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, OneOfBuilder, Type};
        let gain = || {
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .exclusive_minimum(Some(0.0))
                .maximum(Some(1.0))
        };
        OneOfBuilder::new()
            .description(Some(
                "Γ = γI with one γ, or six gains (x, y, z, rx, ry, rz); each in (0, 1]",
            ))
            .item(gain())
            .item(ArrayBuilder::new().items(gain()).min_items(Some(6)).max_items(Some(6)))
            .into()
    }
}

impl utoipa::ToSchema for GammaInput {}

impl GammaInput {
    pub fn gain(&self) -> Result<Gain> {
        let r = match self {
            GammaInput::One(v) => Gain::uniform(*v),
            // Six, not one in a list: what the schema promises.
            GammaInput::Six(v) if v.len() == 6 => Gain::from_slice(v),
            GammaInput::Six(v) => return Err(ConsoleError::invalid("gamma", GainError::Count(v.len()))),
        };
        r.map_err(|e| ConsoleError::invalid("gamma", e))
    }
}

/// Filter cutoffs the API takes lie below this (Hz): the Nyquist
/// frequency of the default 120 Hz (the OpenAPI document says the same).
pub const MAX_CUTOFF_HZ: f64 = 60.0;

/// Settings an operator may change between trials; at least one. A cutoff
/// is also checked against the session's task duration.
#[derive(Debug, Clone, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(min_properties = 1)]
pub struct SettingsPatch {
    #[serde(default, deserialize_with = "json::present")]
    #[schema(nullable = false)]
    pub law: Option<LawName>,
    #[serde(default, deserialize_with = "json::present")]
    #[schema(nullable = false)]
    pub gamma: Option<GammaInput>,
    #[serde(default, deserialize_with = "json::present")]
    #[schema(nullable = false, exclusive_minimum = 0.0, exclusive_maximum = 60.0)]
    pub filter_cutoff_hz: Option<f64>,
    #[serde(default, deserialize_with = "json::present")]
    #[schema(nullable = false)]
    pub filter_enabled: Option<bool>,
    #[serde(default, deserialize_with = "json::present_integer")]
    #[schema(nullable = false, minimum = 1, maximum = 1000)]
    pub patience: Option<usize>,
    #[serde(default, deserialize_with = "json::present_integer")]
    #[schema(nullable = false, minimum = 1, maximum = 1000)]
    pub max_trials: Option<usize>,
    /// `null` turns auto-approval off.
    #[serde(default, deserialize_with = "json::nullable")]
    #[schema(value_type = Option<AutoApprove>)]
    pub auto_approve: Option<Option<AutoApprove>>,
    /// `null` stops stopping at the floor.
    #[serde(default, deserialize_with = "json::nullable")]
    #[schema(value_type = Option<FloorSpec>)]
    pub floor: Option<Option<FloorSpec>>,
    /// `true`: the next trials repeat the command unchanged and learn
    /// nothing (`GET /api/sessions/{id}/floor` then measures the floor);
    /// `false`: learning resumes from where it was.
    #[serde(default, deserialize_with = "json::present")]
    #[schema(nullable = false)]
    pub repeat: Option<bool>,
}

/// One custom-task row `[t, x, y, z, qx, qy, qz, qw]`: exactly eight numbers.
pub struct TaskRow;

impl utoipa::PartialSchema for TaskRow {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
        ArrayBuilder::new()
            .description(Some("[t, x, y, z, qx, qy, qz, qw]: s, m, unit quaternion"))
            .items(ObjectBuilder::new().schema_type(Type::Number))
            .min_items(Some(8))
            .max_items(Some(8))
            .into()
    }
}

impl utoipa::ToSchema for TaskRow {}

impl SettingsPatch {
    /// The patch as typed changes, in a fixed order, each within the bounds
    /// the OpenAPI document gives it.
    pub fn changes(&self) -> Result<Vec<SettingChange>> {
        let mut out = Vec::new();
        if let Some(l) = self.law {
            out.push(SettingChange::Law(l));
        }
        if let Some(g) = &self.gamma {
            out.push(SettingChange::Gamma(Gamma(g.gain()?)));
        }
        if let Some(c) = self.filter_cutoff_hz {
            // The documented bound, whether or not the filter is on now: a
            // cutoff stored while it is off is used once it is turned on.
            if !(c > 0.0 && c < MAX_CUTOFF_HZ) {
                return Err(ConsoleError::invalid(
                    "filter_cutoff_hz",
                    format!("{c} Hz is not above 0 and below {MAX_CUTOFF_HZ} Hz"),
                ));
            }
            out.push(SettingChange::FilterCutoffHz(c));
        }
        if let Some(e) = self.filter_enabled {
            out.push(SettingChange::FilterEnabled(e));
        }
        if let Some(v) = self.patience {
            out.push(SettingChange::Patience(v));
        }
        if let Some(v) = self.max_trials {
            out.push(SettingChange::MaxTrials(v));
        }
        if let Some(a) = self.auto_approve {
            out.push(SettingChange::AutoApprove(a));
        }
        if let Some(f) = self.floor {
            out.push(SettingChange::Floor(f));
        }
        if let Some(r) = self.repeat {
            out.push(SettingChange::Repeat(r));
        }
        if out.is_empty() {
            return Err(ConsoleError::invalid("settings", "nothing to change"));
        }
        Ok(out)
    }
}

/// Checks custom task rows against `limits` before anything is resampled or allocated.
pub fn check_points(limits: &InputLimits, points: &[[f64; 8]]) -> Result<()> {
    if points.len() > limits.max_task_points {
        return Err(ConsoleError::invalid(
            "points",
            format!("{} rows; at most {} are accepted", points.len(), limits.max_task_points),
        ));
    }
    if let Some((row, _)) = points
        .iter()
        .enumerate()
        .find(|(_, p)| p.iter().any(|v| !v.is_finite()))
    {
        return Err(ConsoleError::invalid(
            "points",
            format!("row {row} has a non-finite value"),
        ));
    }
    let (Some(first), Some(last)) = (points.first(), points.last()) else {
        return Ok(());
    };
    let duration = last[0] - first[0];
    if duration.is_nan() || duration > limits.max_task_duration_s {
        return Err(ConsoleError::invalid(
            "points",
            format!(
                "the task lasts {duration} s; at most {} s is accepted (`[server.limits] max_task_duration_s`)",
                limits.max_task_duration_s
            ),
        ));
    }
    Ok(())
}

/// The spec a create request asks for, with defaults filled in.
pub fn spec_for(req: &CreateSession) -> Result<SettingsSpec> {
    let law = req.law.unwrap_or(LawName::of(defaults::LAW));
    let gain = match &req.gamma {
        Some(g) => g.gain()?,
        None => Gain::uniform(law.kind().default_gain()).expect("valid default"),
    };
    let defaults = FilterSettings::default();
    Ok(SettingsSpec {
        law,
        gamma: Gamma(gain),
        filter_enabled: req.filter_enabled.unwrap_or(true),
        filter_order: defaults.order,
        filter_cutoff_hz: req.filter_cutoff_hz.unwrap_or(defaults.cutoff_hz),
        filter_padlen: defaults.padlen,
        patience: req.patience.unwrap_or(defaults::PATIENCE),
        max_trials: req.max_trials.unwrap_or(defaults::MAX_TRIALS),
        max_gap_fraction: defaults::MAX_GAP_FRACTION,
        auto_approve: req.auto_approve,
        floor: req.floor,
        repeat: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cutoff_outside_its_bounds_is_refused_even_with_the_filter_off() {
        for c in [0.0, -1.0, 60.0, f64::NAN] {
            let patch = SettingsPatch {
                filter_cutoff_hz: Some(c),
                filter_enabled: Some(false),
                ..SettingsPatch::default()
            };
            match patch.changes() {
                Err(ConsoleError::Invalid { field, .. }) => assert_eq!(field, "filter_cutoff_hz"),
                other => panic!("{c}: {other:?}"),
            }
        }
        let ok = SettingsPatch {
            filter_cutoff_hz: Some(2.0),
            ..SettingsPatch::default()
        };
        assert_eq!(ok.changes().unwrap(), vec![SettingChange::FilterCutoffHz(2.0)]);
    }
}
