//! A session's settings: the stored spec, the learning law by name, the
//! typed change a patch field becomes, and the checks a whole spec must pass.

use ilc_core::filter::ZeroPhaseFilter;
use ilc_core::ilc::{Gain, LawKind};
use serde::{Deserialize, Serialize};

use super::preview::Preview;
use crate::error::ConsoleError;
use crate::learning::{FilterSettings, Learner, LearnerSettings, defaults};

type Result<T> = std::result::Result<T, ConsoleError>;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
pub struct SettingsSpec {
    pub law: LawName,
    pub gamma: Gamma,
    pub filter_enabled: bool,
    pub filter_order: usize,
    pub filter_cutoff_hz: f64,
    pub filter_padlen: usize,
    pub patience: usize,
    pub max_trials: usize,
    pub max_gap_fraction: f64,
    /// Approve automatically when the preview stays within these bounds.
    pub auto_approve: Option<AutoApprove>,
    /// Stop at the measured repeatability floor.
    #[serde(default)]
    pub floor: Option<FloorSpec>,
    /// Repeat the command unchanged (learn nothing) to measure the floor.
    #[serde(default)]
    pub repeat: bool,
}

/// The repeatability floor a session stops at: e_norm × factor.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FloorSpec {
    /// The measured floor (e_norm of the non-repeatable error), in (0, 1).
    #[schema(exclusive_minimum = 0.0, exclusive_maximum = 1.0)]
    pub e_norm: f64,
    /// Stop at `factor · e_norm`, 1 to 100; 1.5 by default.
    #[serde(default = "default_floor_factor")]
    #[schema(minimum = 1.0, maximum = 100.0)]
    pub factor: f64,
}

fn default_floor_factor() -> f64 {
    ilc_core::ilc::FloorTarget::DEFAULT_FACTOR
}

/// Bounds within which a plan is approved without an operator.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AutoApprove {
    /// Largest allowed change of any joint from the previous command (rad),
    /// in (0, [`AutoApprove::MAX_CHANGE_RAD`]].
    #[schema(exclusive_minimum = 0.0, maximum = 3.0)]
    pub max_change_rad: f64,
    /// Largest allowed joint speed in the command (rad/s), in
    /// (0, [`AutoApprove::MAX_SPEED_RAD_S`]].
    #[schema(exclusive_minimum = 0.0, maximum = 50.0)]
    pub max_speed_rad_s: f64,
}

impl AutoApprove {
    /// The largest bound on a joint's change: nearly half a turn (beyond
    /// it, a bound no longer bounds anything).
    pub const MAX_CHANGE_RAD: f64 = 3.0;
    /// The largest bound on a joint's speed (no arm joint runs faster).
    pub const MAX_SPEED_RAD_S: f64 = 50.0;

    /// Whether `preview` stays within the bounds: every sample solved, no
    /// joint faster, none changed more from the previous command (the
    /// first trial has none, so it is never approved automatically).
    pub fn admits(&self, preview: &Preview) -> bool {
        preview.ik_failures.is_empty()
            && preview.peak_speed.iter().all(|&v| v <= self.max_speed_rad_s)
            && preview
                .change_from_previous
                .as_ref()
                .is_some_and(|c| c.iter().all(|&v| v <= self.max_change_rad))
    }
}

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

/// One recorded settings change. Stored as `{"field": …, "value": …}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "field", content = "value", rename_all = "snake_case")]
pub enum SettingChange {
    Law(LawName),
    Gamma(Gamma),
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

    /// Applies the change to the spec and to the live learner (replaying
    /// a stored session's changes, one at a time between its trials).
    pub fn apply(&self, spec: &mut SettingsSpec, learning: &mut Learner) -> Result<()> {
        self.apply_to(spec);
        self.retune(spec, learning)
    }

    /// Tells the live learner about this change, which `spec` already has.
    pub fn retune(&self, spec: &SettingsSpec, learning: &mut Learner) -> Result<()> {
        let settings = settings_from(spec);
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

/// `spec` with `changes` made, in order: what a patch asks for, to be
/// checked whole (`validate_spec`) before anything takes it.
pub fn changed(spec: &SettingsSpec, changes: &[SettingChange]) -> SettingsSpec {
    let mut out = spec.clone();
    for c in changes {
        c.apply_to(&mut out);
    }
    out
}

/// The learner's settings for a stored spec.
pub fn settings_from(spec: &SettingsSpec) -> LearnerSettings {
    LearnerSettings {
        law: spec.law.kind(),
        gain: spec.gamma.0,
        filter: FilterSettings {
            enabled: spec.filter_enabled,
            order: spec.filter_order,
            cutoff_hz: spec.filter_cutoff_hz,
            padlen: spec.filter_padlen,
        },
        stop: defaults::stop_rule(
            spec.patience,
            spec.max_trials,
            spec.floor.map(|f| ilc_core::ilc::FloorTarget {
                e_norm: f.e_norm,
                factor: f.factor,
            }),
        ),
        max_gap_fraction: spec.max_gap_fraction,
    }
}

/// Checks a whole spec for a trial of `samples` at `rate_hz`; a refused
/// spec names its field and the bound.
pub fn validate_spec(spec: &SettingsSpec, rate_hz: f64, samples: usize) -> Result<()> {
    let duration_s = samples as f64 / rate_hz;
    if spec.filter_enabled {
        // Zero-phase filtering pads both ends: a shorter trial cannot be filtered.
        if samples <= spec.filter_padlen {
            return Err(ConsoleError::invalid(
                "filter_enabled",
                format!(
                    "the task has {samples} samples; the filter needs more than its padding of {} ({:.2} s); turn the filter off for so short a task",
                    spec.filter_padlen,
                    spec.filter_padlen as f64 / rate_hz
                ),
            ));
        }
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
    let max = defaults::MAX_SESSION_TRIALS;
    if spec.max_trials == 0 || spec.max_trials > max {
        return Err(ConsoleError::invalid(
            "max_trials",
            format!("must be between 1 and {max}, got {}", spec.max_trials),
        ));
    }
    if spec.patience == 0 || spec.patience > max {
        return Err(ConsoleError::invalid(
            "patience",
            format!("must be between 1 and {max}, got {}", spec.patience),
        ));
    }
    if let Some(a) = spec.auto_approve {
        if !(a.max_change_rad > 0.0 && a.max_change_rad <= AutoApprove::MAX_CHANGE_RAD) {
            return Err(ConsoleError::invalid(
                "auto_approve.max_change_rad",
                format!(
                    "must be in (0, {}], got {}",
                    AutoApprove::MAX_CHANGE_RAD,
                    a.max_change_rad
                ),
            ));
        }
        if !(a.max_speed_rad_s > 0.0 && a.max_speed_rad_s <= AutoApprove::MAX_SPEED_RAD_S) {
            return Err(ConsoleError::invalid(
                "auto_approve.max_speed_rad_s",
                format!(
                    "must be in (0, {}], got {}",
                    AutoApprove::MAX_SPEED_RAD_S,
                    a.max_speed_rad_s
                ),
            ));
        }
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

/// Γ as requests, manifests and events carry it: the core's [`Gain`],
/// written as its six values (x, y, z, rx, ry, rz), each in (0, 1], and
/// checked once, when parsed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gamma(pub Gain);

impl Serialize for Gamma {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.values().serialize(s)
    }
}

impl<'de> Deserialize<'de> for Gamma {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Gamma, D::Error> {
        let values = <[f64; 6]>::deserialize(d)?;
        Gain::new(values).map(Gamma).map_err(serde::de::Error::custom)
    }
}

impl utoipa::PartialSchema for Gamma {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
        ArrayBuilder::new()
            .description(Some("Γ's diagonal (x, y, z, rx, ry, rz), each in (0, 1]"))
            .items(
                ObjectBuilder::new()
                    .schema_type(Type::Number)
                    .exclusive_minimum(Some(0.0))
                    .maximum(Some(1.0)),
            )
            .min_items(Some(6))
            .max_items(Some(6))
            .into()
    }
}

impl utoipa::ToSchema for Gamma {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_store_as_field_and_value() {
        let c = SettingChange::Gamma(Gamma(Gain::uniform(0.5).unwrap()));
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
