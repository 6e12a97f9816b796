//! The ILC convergence condition on the identified dynamics (Norrlöf's
//! theorem, frequency by frequency): a law whose trial-to-trial error
//! operator contracts at every frequency, `|1 − L(ω)·G(ω)| ≤ 1`, makes the
//! error shrink monotonically (in the 2-norm, for trials long against the
//! servo's memory); one that exceeds 1 somewhere grows the error there.
//!
//! For the laws of this crate, with `Q(ω) = |H(ω)|²` the zero-phase
//! Butterworth filter's gain (1 without a filter):
//! - `paper`: `L = γ·Q` (so `ρ = |1 − γ·Q·G|`);
//! - `secant`: `L = γ·s·Q / Ĝ₀`, the static model's inverse scaled by the
//!   law's step;
//! - norm-optimal, weight `w`: `L = conj(Ĝ) / (|Ĝ|² + w)`.
//!
//! The model is uncertain: each axis's `uncertainty` bounds `|G − Ĝ|/|Ĝ|`,
//! so the factor is checked at its worst over that disc,
//! `|1 − L·Ĝ| + |L·Ĝ|·δ`.

use std::f64::consts::PI;

use nalgebra::Complex;

use super::dynamics::{AxisModel, Dynamics, Unidentified, frequency_grid};
use crate::filter::ZeroPhaseFilter;

/// Frequencies the check evaluates, from 0 to Nyquist.
pub const CHECK_FREQUENCIES: usize = 256;
/// A factor this close above 1 still counts as contracting: 0.1 % growth a
/// trial (×1.03 over 30 trials), which a law with a zero-phase filter has
/// wherever the servo lags past 90° and the filter all but removes the
/// error. Past it the growth shows within a session.
pub const GROWTH_TOLERANCE: f64 = 1e-3;

/// What the check concludes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Every axis contracts at every frequency, across the model's band.
    Monotonic,
    /// Some axis grows at some frequency: the error will rise there.
    NotMonotonic,
    /// The data cannot tell (see the reason).
    Unknown,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Monotonic => "monotonic",
            Verdict::NotMonotonic => "not_monotonic",
            Verdict::Unknown => "unknown",
        }
    }
}

/// The learning operator of one trial's update, per axis.
#[derive(Debug, Clone, Copy)]
pub enum Operator<'a> {
    Paper {
        gain: [f64; 6],
        filter: Option<&'a ZeroPhaseFilter>,
    },
    Secant {
        gain: [f64; 6],
        /// The law's current step scale (1 until it halves).
        step_scale: f64,
        /// Ĝ₀'s diagonal: the static gain the law divides by, per axis.
        static_gain: [f64; 6],
        filter: Option<&'a ZeroPhaseFilter>,
    },
    NormOptimal {
        /// `w` of `‖e‖² + w‖Δu‖²`.
        weight: f64,
    },
}

/// One axis's factor against frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisFactor {
    pub hz: Vec<f64>,
    /// `|1 − L·Ĝ|` on the model.
    pub nominal: Vec<f64>,
    /// Its worst across the model's uncertainty.
    pub robust: Vec<f64>,
}

/// The check's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    pub verdict: Verdict,
    /// The largest robust factor, the axis (0–5: x, y, z, rx, ry, rz) and
    /// the frequency (Hz) where it occurs; `None` when unknown.
    pub worst: Option<(f64, usize, f64)>,
    /// Why the verdict is `Unknown`: the first axis without a model.
    pub unknown: Option<(usize, Unidentified)>,
    /// Per axis, the factor against frequency (for plots); empty when unknown.
    pub axes: Vec<AxisFactor>,
}

/// `|H(e^{jω})|²` of the forward-backward filter at `hz`.
fn filter_gain(filter: Option<&ZeroPhaseFilter>, hz: f64, rate_hz: f64) -> f64 {
    let Some(f) = filter else { return 1.0 };
    let zi = Complex::from_polar(1.0, -2.0 * PI * hz / rate_hz);
    let eval = |c: &[f64]| c.iter().rev().fold(Complex::new(0.0, 0.0), |acc, &v| acc * zi + v);
    let h = eval(&f.filter.b) / eval(&f.filter.a);
    h.norm_sqr()
}

/// `L(ω)·Ĝ(ω)` for one axis.
fn loop_gain(op: &Operator<'_>, axis: usize, model: &AxisModel, hz: f64, rate_hz: f64) -> Complex<f64> {
    let g = model.response(hz, rate_hz);
    match op {
        Operator::Paper { gain, filter } => g * (gain[axis] * filter_gain(*filter, hz, rate_hz)),
        Operator::Secant {
            gain,
            step_scale,
            static_gain,
            filter,
        } => g * (gain[axis] * step_scale * filter_gain(*filter, hz, rate_hz) / static_gain[axis]),
        Operator::NormOptimal { weight } => {
            let m = g.norm_sqr();
            Complex::new(m / (m + weight), 0.0)
        }
    }
}

/// Checks `op` on `dynamics` at [`CHECK_FREQUENCIES`] frequencies.
pub fn check(dynamics: &Dynamics, op: &Operator<'_>) -> Convergence {
    if let Some((axis, why)) = dynamics
        .axes
        .iter()
        .enumerate()
        .find_map(|(k, a)| a.err().map(|e| (k, e)))
    {
        return Convergence {
            verdict: Verdict::Unknown,
            worst: None,
            unknown: Some((axis, why)),
            axes: Vec::new(),
        };
    }
    let hz = frequency_grid(dynamics.rate_hz, CHECK_FREQUENCIES);
    let mut worst: (f64, usize, f64) = (0.0, 0, 0.0);
    let mut axes = Vec::with_capacity(6);
    for (axis, model) in dynamics.axes.iter().enumerate() {
        let model = model.as_ref().expect("checked above");
        let (mut nominal, mut robust) = (Vec::with_capacity(hz.len()), Vec::with_capacity(hz.len()));
        for &f in &hz {
            let lg = loop_gain(op, axis, model, f, dynamics.rate_hz);
            let n = (Complex::new(1.0, 0.0) - lg).norm();
            let r = n + lg.norm() * model.uncertainty;
            if r > worst.0 {
                worst = (r, axis, f);
            }
            nominal.push(n);
            robust.push(r);
        }
        axes.push(AxisFactor {
            hz: hz.clone(),
            nominal,
            robust,
        });
    }
    Convergence {
        verdict: if worst.0 <= 1.0 + GROWTH_TOLERANCE {
            Verdict::Monotonic
        } else {
            Verdict::NotMonotonic
        },
        worst: Some(worst),
        unknown: None,
        axes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: f64 = 120.0;

    fn dynamics(natural_hz: f64, delay_samples: usize, uncertainty: f64) -> Dynamics {
        let m = AxisModel {
            gain: 1.0,
            natural_hz,
            damping: 0.7,
            delay_samples,
            fit: 1.0,
            uncertainty,
        };
        Dynamics {
            rate_hz: RATE,
            axes: [Ok(m); 6],
        }
    }

    #[test]
    fn an_unfiltered_full_gain_on_a_lagging_servo_is_not_monotonic() {
        // The setting that diverged: paper law, Γ 1, no filter, a
        // 1.5 Hz servo. Past the servo's corner the phase lag exceeds 90°.
        let d = dynamics(1.5, 6, 0.0);
        let c = check(
            &d,
            &Operator::Paper {
                gain: [1.0; 6],
                filter: None,
            },
        );
        assert_eq!(c.verdict, Verdict::NotMonotonic);
        let (factor, _, hz) = c.worst.unwrap();
        assert!(factor > 1.2 && hz > 1.0, "{factor} at {hz} Hz");
    }

    #[test]
    fn the_papers_setting_is_monotonic_on_a_fast_servo_and_not_on_a_slow_one() {
        let filter = ZeroPhaseFilter::paper();
        let d = dynamics(6.0, 1, 0.0);
        let c = check(
            &d,
            &Operator::Paper {
                gain: [0.3; 6],
                filter: Some(&filter),
            },
        );
        assert_eq!(c.verdict, Verdict::Monotonic, "{:?}", c.worst);
        // At 0 Hz the factor is 1 − γ: the learning there.
        assert!((c.axes[0].nominal[0] - 0.7).abs() < 1e-9);
        // The slow servo: the same law grows the error near 1.4 Hz.
        let slow = check(
            &dynamics(1.5, 6, 0.0),
            &Operator::Paper {
                gain: [0.3; 6],
                filter: Some(&filter),
            },
        );
        assert_eq!(slow.verdict, Verdict::NotMonotonic, "{:?}", slow.worst);
    }

    #[test]
    fn the_uncertainty_band_can_turn_a_verdict() {
        let filter = ZeroPhaseFilter::paper();
        let op = Operator::Paper {
            gain: [1.0; 6],
            filter: Some(&filter),
        };
        assert_eq!(check(&dynamics(6.0, 1, 0.0), &op).verdict, Verdict::Monotonic);
        assert_eq!(check(&dynamics(6.0, 1, 1.2), &op).verdict, Verdict::NotMonotonic);
    }

    #[test]
    fn norm_optimal_contracts_everywhere_on_its_own_model() {
        let c = check(&dynamics(1.0, 12, 0.0), &Operator::NormOptimal { weight: 1e-3 });
        assert_eq!(c.verdict, Verdict::Monotonic);
        assert!(c.axes.iter().all(|a| a.nominal.iter().all(|&f| f <= 1.0)));
        assert!(c.axes[0].nominal[0] < 0.01, "fast at low frequency");
    }

    #[test]
    fn without_a_model_the_verdict_is_unknown_with_the_reason() {
        let mut d = dynamics(2.0, 0, 0.0);
        d.axes[4] = Err(Unidentified::TooFewTrials);
        let c = check(
            &d,
            &Operator::Paper {
                gain: [0.3; 6],
                filter: None,
            },
        );
        assert_eq!(c.verdict, Verdict::Unknown);
        assert_eq!(c.unknown, Some((4, Unidentified::TooFewTrials)));
    }
}
