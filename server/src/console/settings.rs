//! Session settings: the request to create a session, the patch between
//! trials, the typed change each patch field becomes, and their validation.

use ilc_core::filter::ZeroPhaseFilter;
use ilc_core::ilc::{Gain, GainError, LawKind, StopRule};
use serde::{Deserialize, Serialize};

use super::error::ConsoleError;
use super::manifest::{AutoApprove, FloorSpec, SettingsSpec};
use crate::config::InputLimits;
use crate::learning::{FilterSettings, Session, SessionSettings};

type Result<T> = std::result::Result<T, ConsoleError>;

/// A learning law by name, as requests and manifests spell it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LawName {
    Paper,
    Secant,
}

impl LawName {
    pub fn of(kind: LawKind) -> LawName {
        match kind {
            LawKind::Paper => LawName::Paper,
            LawKind::Secant => LawName::Secant,
        }
    }

    pub fn kind(self) -> LawKind {
        match self {
            LawName::Paper => LawKind::Paper,
            LawName::Secant => LawKind::Secant,
        }
    }
}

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
    #[schema(max_items = 100_000, value_type = Option<Vec<TaskRow>>)]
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
    #[serde(default, deserialize_with = "integral::option")]
    #[schema(minimum = 1, maximum = 1000)]
    pub patience: Option<usize>,
    /// The trial budget.
    #[serde(default, deserialize_with = "integral::option")]
    #[schema(minimum = 1, maximum = 1000)]
    pub max_trials: Option<usize>,
    #[serde(default)]
    pub auto_approve: Option<AutoApprove>,
    /// Stop at a measured repeatability floor (see `ilc-console floor`).
    #[serde(default)]
    pub floor: Option<FloorSpec>,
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

/// Settings an operator may change between trials; at least one. A cutoff
/// is also checked against the session's task duration.
#[derive(Debug, Clone, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(min_properties = 1)]
pub struct SettingsPatch {
    pub law: Option<LawName>,
    pub gamma: Option<GammaInput>,
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 60.0)]
    pub filter_cutoff_hz: Option<f64>,
    pub filter_enabled: Option<bool>,
    #[serde(default, deserialize_with = "integral::option")]
    #[schema(minimum = 1, maximum = 1000)]
    pub patience: Option<usize>,
    #[serde(default, deserialize_with = "integral::option")]
    #[schema(minimum = 1, maximum = 1000)]
    pub max_trials: Option<usize>,
    /// `null` turns auto-approval off.
    #[serde(default, with = "double_option")]
    #[schema(value_type = Option<AutoApprove>)]
    pub auto_approve: Option<Option<AutoApprove>>,
    /// `null` stops stopping at the floor.
    #[serde(default, with = "double_option")]
    #[schema(value_type = Option<FloorSpec>)]
    pub floor: Option<Option<FloorSpec>>,
    /// `true`: the next trials repeat the command unchanged and learn
    /// nothing (`GET /api/sessions/{id}/floor` then measures the floor);
    /// `false`: learning resumes from where it was.
    #[serde(default)]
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

/// Counts as JSON Schema's `integer` means them: `3` and `3.0` alike, so a
/// client that writes every number as a float is not refused.
mod integral {
    use serde::{Deserialize, Deserializer, de::Error};

    pub fn option<'de, D: Deserializer<'de>>(d: D) -> Result<Option<usize>, D::Error> {
        match Option::<f64>::deserialize(d)? {
            None => Ok(None),
            Some(v) if v.fract() == 0.0 && (0.0..=usize::MAX as f64).contains(&v) => Ok(Some(v as usize)),
            Some(v) => Err(D::Error::custom(format!("expected a non-negative integer, got {v}"))),
        }
    }
}

mod double_option {
    use serde::{Deserialize, Deserializer};
    pub fn deserialize<'de, T: Deserialize<'de>, D: Deserializer<'de>>(d: D) -> Result<Option<Option<T>>, D::Error> {
        Option::<T>::deserialize(d).map(Some)
    }
}

/// One recorded settings change. Stored as `{"field": …, "value": …}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "field", content = "value", rename_all = "snake_case")]
pub enum SettingChange {
    Law(LawName),
    Gamma([f64; 6]),
    FilterCutoffHz(f64),
    FilterEnabled(bool),
    Patience(usize),
    MaxTrials(usize),
    AutoApprove(Option<AutoApprove>),
    Floor(Option<FloorSpec>),
    Repeat(bool),
}

impl SettingChange {
    pub fn field(&self) -> &'static str {
        match self {
            SettingChange::Law(_) => "law",
            SettingChange::Gamma(_) => "gamma",
            SettingChange::FilterCutoffHz(_) => "filter_cutoff_hz",
            SettingChange::FilterEnabled(_) => "filter_enabled",
            SettingChange::Patience(_) => "patience",
            SettingChange::MaxTrials(_) => "max_trials",
            SettingChange::AutoApprove(_) => "auto_approve",
            SettingChange::Floor(_) => "floor",
            SettingChange::Repeat(_) => "repeat",
        }
    }

    pub fn value(&self) -> serde_json::Value {
        serde_json::to_value(self)
            .map(|mut v| v["value"].take())
            .unwrap_or_default()
    }

    pub fn apply_to(&self, spec: &mut SettingsSpec) {
        match *self {
            SettingChange::Law(l) => spec.law = l,
            SettingChange::Gamma(g) => spec.gamma = g,
            SettingChange::FilterCutoffHz(c) => spec.filter_cutoff_hz = c,
            SettingChange::FilterEnabled(e) => spec.filter_enabled = e,
            SettingChange::Patience(p) => spec.patience = p,
            SettingChange::MaxTrials(m) => spec.max_trials = m,
            SettingChange::AutoApprove(a) => spec.auto_approve = a,
            SettingChange::Floor(f) => spec.floor = f,
            SettingChange::Repeat(r) => spec.repeat = r,
        }
    }

    /// Applies the change to the spec and to the live learner.
    pub fn apply(&self, spec: &mut SettingsSpec, learning: &mut Session) -> Result<()> {
        self.apply_to(spec);
        let settings = settings_from(spec)?;
        match self {
            SettingChange::Law(_) => learning.set_law(settings.law),
            SettingChange::Gamma(_) => learning.set_gain(settings.gain),
            SettingChange::FilterCutoffHz(_) | SettingChange::FilterEnabled(_) => learning
                .set_filter(settings.filter)
                .map_err(|e| ConsoleError::invalid("filter_cutoff_hz", e))?,
            SettingChange::Patience(_) | SettingChange::MaxTrials(_) | SettingChange::Floor(_) => {
                learning.set_stop_rule(settings.stop)
            }
            SettingChange::AutoApprove(_) => {}
            SettingChange::Repeat(r) => learning.set_repeating(*r),
        }
        Ok(())
    }
}

impl SettingsPatch {
    /// The patch as typed changes, in a fixed order.
    pub fn changes(&self) -> Result<Vec<SettingChange>> {
        let mut out = Vec::new();
        if let Some(l) = self.law {
            out.push(SettingChange::Law(l));
        }
        if let Some(g) = &self.gamma {
            out.push(SettingChange::Gamma(g.gain()?.values()));
        }
        if let Some(c) = self.filter_cutoff_hz {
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

/// The learner's settings for a stored spec.
pub fn settings_from(spec: &SettingsSpec) -> Result<SessionSettings> {
    let gain = Gain::new(spec.gamma).map_err(|e| ConsoleError::invalid("gamma", e))?;
    Ok(SessionSettings {
        law: spec.law.kind(),
        gain,
        filter: FilterSettings {
            enabled: spec.filter_enabled,
            order: spec.filter_order,
            cutoff_hz: spec.filter_cutoff_hz,
            padlen: spec.filter_padlen,
        },
        stop: StopRule {
            patience: spec.patience,
            max_trials: spec.max_trials,
            min_relative_improvement: 0.0,
            floor: spec.floor.map(|f| ilc_core::ilc::FloorTarget {
                e_norm: f.e_norm,
                factor: f.factor,
            }),
        },
        max_gap_fraction: spec.max_gap_fraction,
    })
}

/// The spec a create request asks for, with defaults filled in.
pub fn spec_for(req: &CreateSession) -> Result<SettingsSpec> {
    let law = req.law.unwrap_or(LawName::Paper);
    let gain = match &req.gamma {
        Some(g) => g.gain()?,
        None => Gain::uniform(law.kind().default_gain()).expect("valid default"),
    };
    let defaults = FilterSettings::default();
    Ok(SettingsSpec {
        law,
        gamma: gain.values(),
        filter_enabled: req.filter_enabled.unwrap_or(true),
        filter_order: defaults.order,
        filter_cutoff_hz: req.filter_cutoff_hz.unwrap_or(defaults.cutoff_hz),
        filter_padlen: defaults.padlen,
        patience: req.patience.unwrap_or(3),
        max_trials: req.max_trials.unwrap_or(30),
        max_gap_fraction: 0.05,
        auto_approve: req.auto_approve,
        floor: req.floor,
        repeat: false,
    })
}

/// Checks a whole spec for a trial of `duration_s`; a refused spec names
/// its field and the bound.
pub fn validate_spec(spec: &SettingsSpec, rate_hz: f64, duration_s: f64) -> Result<()> {
    Gain::new(spec.gamma).map_err(|e| ConsoleError::invalid("gamma", e))?;
    if spec.filter_enabled {
        // Below one cycle per trial the filter passes nothing of the error.
        let lowest = 1.0 / duration_s.max(1.0 / rate_hz);
        if spec.filter_cutoff_hz.is_nan() || spec.filter_cutoff_hz < lowest {
            return Err(ConsoleError::invalid(
                "filter_cutoff_hz",
                format!(
                    "{} Hz is below one cycle per trial ({lowest:.4} Hz for this {duration_s} s task); the range is {lowest:.4} Hz to below {} Hz",
                    spec.filter_cutoff_hz,
                    rate_hz / 2.0
                ),
            ));
        }
        ZeroPhaseFilter::new(spec.filter_order, spec.filter_cutoff_hz, rate_hz, spec.filter_padlen)
            .map_err(|e| ConsoleError::invalid("filter_cutoff_hz", e))?;
    }
    if spec.max_trials == 0 || spec.max_trials > 1000 {
        return Err(ConsoleError::invalid(
            "max_trials",
            format!("must be between 1 and 1000, got {}", spec.max_trials),
        ));
    }
    if spec.patience == 0 || spec.patience > 1000 {
        return Err(ConsoleError::invalid(
            "patience",
            format!("must be between 1 and 1000, got {}", spec.patience),
        ));
    }
    if let Some(a) = spec.auto_approve
        && !(a.max_change_rad > 0.0 && a.max_speed_rad_s > 0.0)
    {
        return Err(ConsoleError::invalid("auto_approve", "bounds must be > 0"));
    }
    if let Some(f) = spec.floor {
        if !(f.e_norm > 0.0 && f.e_norm < 1.0) {
            return Err(ConsoleError::invalid(
                "floor",
                format!("e_norm must be in (0, 1), got {}", f.e_norm),
            ));
        }
        if !(1.0..=100.0).contains(&f.factor) {
            return Err(ConsoleError::invalid(
                "floor",
                format!("factor must be 1 to 100, got {}", f.factor),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_store_as_field_and_value() {
        let c = SettingChange::Gamma([0.5; 6]);
        let v = serde_json::to_value(&c).unwrap();
        assert_eq!(v["field"], "gamma");
        assert_eq!(v["value"][0], 0.5);
        assert_eq!(c.value(), serde_json::json!([0.5, 0.5, 0.5, 0.5, 0.5, 0.5]));
        let back: SettingChange =
            serde_json::from_value(serde_json::json!({"field": "law", "value": "secant"})).unwrap();
        assert_eq!(back, SettingChange::Law(LawName::Secant));
        let off: SettingChange =
            serde_json::from_value(serde_json::json!({"field": "auto_approve", "value": null})).unwrap();
        assert_eq!(off, SettingChange::AutoApprove(None));
    }
}
