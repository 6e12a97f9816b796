//! The robot's dynamics as the learner sees them, identified from trials
//! already run: per task axis, how a change of the commanded offset
//! (`X_des ⊖ X_ref`) between two trials moves the measured tool.
//!
//! Trial-to-trial differences are used, not single trials: the repeatable
//! error (the kinematic model's) is the same in both trials and cancels,
//! so what is left is the servo's answer to the change of command.
//!
//! The model per axis is parametric, a delay of whole samples and a
//! second-order servo, `k ωn² / (s² + 2ζωn s + ωn²) · e^(−s d T)`, made
//! discrete with the bilinear transform. A low-order model extrapolates
//! past the frequencies the path excites (an impulse response is known only
//! where it was excited), and a delay plus a second-order lag is what a
//! position servo, hydraulic or electric, looks like from outside. It is
//! fitted by a grid over (d, ωn, ζ) with `k` in closed form; each pair of
//! consecutive trials is also fitted alone, and the spread of those fits
//! is the model's uncertainty.

use std::f64::consts::PI;

use nalgebra::{Complex, Vector6};

/// Delays tried, in samples (at 120 Hz: 0 to 0.2 s).
pub const MAX_DELAY_SAMPLES: usize = 24;
/// Natural frequencies tried: from this…
pub const MIN_NATURAL_HZ: f64 = 0.2;
/// …to this, on a log grid.
pub const MAX_NATURAL_HZ: f64 = 30.0;
/// A fit explaining less of the change than this says nothing.
pub const MIN_FIT: f64 = 0.8;
/// A change of command smaller than this (RMS, m or rad) cannot be told
/// from the noise: the axis is not identified.
pub const MIN_EXCITATION: f64 = 1e-6;

const NATURAL_STEPS: usize = 48;
const DAMPINGS: [f64; 9] = [0.3, 0.4, 0.5, 0.6, 0.7, 0.85, 1.0, 1.3, 1.7];

/// One axis's identified servo.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisModel {
    /// Static gain (1: the axis goes where it is told, in the end).
    pub gain: f64,
    pub natural_hz: f64,
    pub damping: f64,
    pub delay_samples: usize,
    /// Share of the measured change the model explains (1 − SSE/SST).
    pub fit: f64,
    /// The largest relative distance of any one trial pair's fit from this
    /// one, over the frequencies up to Nyquist: |Ĝ_pair − Ĝ| / |Ĝ|.
    pub uncertainty: f64,
}

/// Why an axis has no model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unidentified {
    /// One trial, or none: there is no change to learn from.
    TooFewTrials,
    /// The command barely changed on this axis.
    NotExcited,
    /// No model of the family explains the change (fit below [`MIN_FIT`]).
    PoorFit,
}

impl Unidentified {
    pub fn as_str(self) -> &'static str {
        match self {
            Unidentified::TooFewTrials => "too_few_trials",
            Unidentified::NotExcited => "not_excited",
            Unidentified::PoorFit => "poor_fit",
        }
    }
}

/// The six axes' models, each known or not (with the reason).
#[derive(Debug, Clone, PartialEq)]
pub struct Dynamics {
    pub rate_hz: f64,
    pub axes: [Result<AxisModel, Unidentified>; 6],
}

/// One trial as identification needs it: the commanded offsets and the
/// measured ones (`X_act ⊖ X_ref`), per sample.
#[derive(Debug, Clone, Copy)]
pub struct TrialSignals<'a> {
    pub commanded: &'a [Vector6<f64>],
    pub measured: &'a [Vector6<f64>],
}

impl AxisModel {
    /// The discrete frequency response at `hz`.
    pub fn response(&self, hz: f64, rate_hz: f64) -> Complex<f64> {
        let zi = Complex::from_polar(1.0, -2.0 * PI * hz / rate_hz);
        let (b, a) = biquad(self.natural_hz, self.damping, rate_hz);
        let num = zi * zi * b[2] + zi * b[1] + b[0];
        let den = zi * zi * a[2] + zi * a[1] + 1.0;
        let mut g = num / den * self.gain;
        for _ in 0..self.delay_samples {
            g *= zi;
        }
        g
    }

    /// The model's answer to `u` from rest (the impulse response applied).
    pub fn simulate(&self, u: &[f64], rate_hz: f64) -> Vec<f64> {
        let mut y = lag(u, self.natural_hz, self.damping, rate_hz);
        y.iter_mut().for_each(|v| *v *= self.gain);
        delay(&y, self.delay_samples)
    }

    /// The first `n` samples of the impulse response (for lifted laws).
    pub fn impulse(&self, n: usize, rate_hz: f64) -> Vec<f64> {
        let mut u = vec![0.0; n];
        if n > 0 {
            u[0] = 1.0;
        }
        self.simulate(&u, rate_hz)
    }
}

/// Identifies each axis from consecutive pairs of `trials` (oldest first).
pub fn identify(trials: &[TrialSignals<'_>], rate_hz: f64) -> Dynamics {
    let axes = std::array::from_fn(|axis| identify_axis(trials, axis, rate_hz));
    Dynamics { rate_hz, axes }
}

/// The changes of command and answer between consecutive trials on one axis.
fn pairs(trials: &[TrialSignals<'_>], axis: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    trials
        .windows(2)
        .filter_map(|w| {
            let n = w[0]
                .commanded
                .len()
                .min(w[1].commanded.len())
                .min(w[0].measured.len())
                .min(w[1].measured.len());
            if n < 8 {
                return None;
            }
            // Each trial starts with the robot settled at its first command,
            // so the changes are counted from there (a step at t = 0 that
            // the servo never had to follow is not in the data).
            let du0 = w[1].commanded[0][axis] - w[0].commanded[0][axis];
            let dy0 = w[1].measured[0][axis] - w[0].measured[0][axis];
            let du: Vec<f64> = (0..n)
                .map(|t| w[1].commanded[t][axis] - w[0].commanded[t][axis] - du0)
                .collect();
            let dy: Vec<f64> = (0..n)
                .map(|t| w[1].measured[t][axis] - w[0].measured[t][axis] - dy0)
                .collect();
            (du.iter().all(|v| v.is_finite()) && dy.iter().all(|v| v.is_finite())).then_some((du, dy))
        })
        .collect()
}

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

/// The best (d, ωn, ζ, k) for `pairs`, with its fit.
fn fit(pairs: &[(Vec<f64>, Vec<f64>)], rate_hz: f64) -> Option<AxisModel> {
    let nyquist = rate_hz / 2.0;
    let hi = MAX_NATURAL_HZ.min(nyquist * 0.9);
    let mut best: Option<(f64, AxisModel)> = None;
    let sst: f64 = pairs.iter().flat_map(|(_, dy)| dy.iter()).map(|v| v * v).sum();
    if sst <= 0.0 {
        return None;
    }
    for step in 0..NATURAL_STEPS {
        let natural_hz = MIN_NATURAL_HZ * (hi / MIN_NATURAL_HZ).powf(step as f64 / (NATURAL_STEPS - 1) as f64);
        for &damping in &DAMPINGS {
            let lagged: Vec<Vec<f64>> = pairs
                .iter()
                .map(|(du, _)| lag(du, natural_hz, damping, rate_hz))
                .collect();
            for delay_samples in 0..=MAX_DELAY_SAMPLES {
                // k = Σ x·y / Σ x² over every pair, x the delayed lag of Δu.
                let (mut xy, mut xx) = (0.0, 0.0);
                for ((_, dy), x) in pairs.iter().zip(&lagged) {
                    for t in delay_samples..dy.len() {
                        let xv = x[t - delay_samples];
                        xy += xv * dy[t];
                        xx += xv * xv;
                    }
                }
                if xx <= 0.0 {
                    continue;
                }
                let gain = xy / xx;
                // Σ(y − k·x)² at the least-squares k, with x = 0 before the delay.
                let sse = sst - xy * xy / xx;
                let fit = 1.0 - sse / sst;
                if best.as_ref().is_none_or(|(f, _)| fit > *f) {
                    best = Some((
                        fit,
                        AxisModel {
                            gain,
                            natural_hz,
                            damping,
                            delay_samples,
                            fit,
                            uncertainty: 0.0,
                        },
                    ));
                }
            }
        }
    }
    best.map(|(_, m)| m)
}

fn identify_axis(trials: &[TrialSignals<'_>], axis: usize, rate_hz: f64) -> Result<AxisModel, Unidentified> {
    let pairs = pairs(trials, axis);
    if pairs.is_empty() {
        return Err(Unidentified::TooFewTrials);
    }
    let excited: Vec<_> = pairs.into_iter().filter(|(du, _)| rms(du) >= MIN_EXCITATION).collect();
    if excited.is_empty() {
        return Err(Unidentified::NotExcited);
    }
    let mut model = fit(&excited, rate_hz).ok_or(Unidentified::NotExcited)?;
    if model.fit < MIN_FIT || model.gain <= 0.0 {
        return Err(Unidentified::PoorFit);
    }
    // Each pair alone: how far its model strays from the joint one.
    let grid = frequency_grid(rate_hz, 64);
    let mut spread: f64 = 0.0;
    if excited.len() >= 2 {
        for pair in &excited {
            if let Some(alone) = fit(std::slice::from_ref(pair), rate_hz) {
                for &hz in &grid {
                    let g = model.response(hz, rate_hz);
                    let ga = alone.response(hz, rate_hz);
                    spread = spread.max((ga - g).norm() / g.norm().max(1e-12));
                }
            }
        }
    } else {
        // One pair: its own residual is all there is to go on.
        spread = (1.0 - model.fit).max(0.0).sqrt();
    }
    model.uncertainty = spread;
    Ok(model)
}

/// `n` frequencies from 0 to Nyquist (Hz), evenly spaced.
pub fn frequency_grid(rate_hz: f64, n: usize) -> Vec<f64> {
    let nyquist = rate_hz / 2.0;
    (0..n).map(|k| nyquist * k as f64 / (n.max(2) - 1) as f64).collect()
}

/// The bilinear transform of `ωn² / (s² + 2ζωn s + ωn²)`, prewarped at ωn:
/// numerator `b` and denominator `a` (a[0] = 1).
fn biquad(natural_hz: f64, damping: f64, rate_hz: f64) -> ([f64; 3], [f64; 3]) {
    let t = 1.0 / rate_hz;
    let w = 2.0 * PI * natural_hz;
    // Prewarp so the discrete corner sits where the continuous one does.
    let c = w / (w * t / 2.0).tan();
    let (w2, c2) = (w * w, c * c);
    let a0 = c2 + 2.0 * damping * w * c + w2;
    let b = [w2 / a0, 2.0 * w2 / a0, w2 / a0];
    let a = [1.0, (2.0 * w2 - 2.0 * c2) / a0, (c2 - 2.0 * damping * w * c + w2) / a0];
    (b, a)
}

/// The unit-gain second-order lag applied to `u` from rest.
fn lag(u: &[f64], natural_hz: f64, damping: f64, rate_hz: f64) -> Vec<f64> {
    let (b, a) = biquad(natural_hz, damping, rate_hz);
    let (mut x1, mut x2, mut y1, mut y2) = (0.0, 0.0, 0.0, 0.0);
    u.iter()
        .map(|&x| {
            let y = b[0] * x + b[1] * x1 + b[2] * x2 - a[1] * y1 - a[2] * y2;
            (x2, x1, y2, y1) = (x1, x, y1, y);
            y
        })
        .collect()
}

fn delay(y: &[f64], d: usize) -> Vec<f64> {
    (0..y.len()).map(|t| if t >= d { y[t - d] } else { 0.0 }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::Rng;

    const RATE: f64 = 120.0;

    /// Offsets of a lemniscate-like path: what a learning law commands.
    fn command(n: usize, scale: f64, phase: f64) -> Vec<Vector6<f64>> {
        (0..n)
            .map(|t| {
                let s = t as f64 / RATE;
                let mut v = Vector6::zeros();
                for k in 0..6 {
                    v[k] = scale * ((2.0 * PI * 0.7 * s + phase + k as f64).sin() + 0.3 * (2.0 * PI * 2.3 * s).sin());
                }
                v
            })
            .collect()
    }

    /// A known plant: each axis a delayed second-order lag, settled at the
    /// first command when the trial starts, plus a repeatable error that
    /// does not depend on the command, plus noise.
    fn run(plant: &AxisModel, commanded: &[Vector6<f64>], noise: f64, rng: &mut Rng) -> Vec<Vector6<f64>> {
        let mut out = vec![Vector6::zeros(); commanded.len()];
        for k in 0..6 {
            // Settled at the first command when the trial starts.
            let u0 = commanded[0][k];
            let u: Vec<f64> = commanded.iter().map(|c| c[k] - u0).collect();
            let y: Vec<f64> = plant.simulate(&u, RATE).iter().map(|y| y + plant.gain * u0).collect();
            for t in 0..u.len() {
                let repeatable = 0.01 * (t as f64 / 50.0).cos();
                out[t][k] = y[t] + repeatable + noise * rng.normal();
            }
        }
        out
    }

    fn plant(natural_hz: f64, damping: f64, delay_samples: usize) -> AxisModel {
        AxisModel {
            gain: 1.0,
            natural_hz,
            damping,
            delay_samples,
            fit: 1.0,
            uncertainty: 0.0,
        }
    }

    #[test]
    fn a_slow_servo_is_identified_from_three_trials_and_the_repeatable_error_cancels() {
        let truth = plant(1.5, 0.7, 6);
        let mut rng = Rng::new(7);
        let cmds: Vec<_> = (0..3)
            .map(|i| command(360, 0.002 * (i + 1) as f64, 0.4 * i as f64))
            .collect();
        let meas: Vec<_> = cmds.iter().map(|c| run(&truth, c, 1e-6, &mut rng)).collect();
        let trials: Vec<_> = cmds
            .iter()
            .zip(&meas)
            .map(|(c, m)| TrialSignals {
                commanded: c,
                measured: m,
            })
            .collect();
        let d = identify(&trials, RATE);
        for axis in &d.axes {
            let m = axis.as_ref().expect("identified");
            assert!(m.fit > 0.98, "{m:?}");
            // The response matches the truth within 10 % up to 5 Hz.
            for hz in [0.0, 0.5, 1.0, 2.0, 5.0] {
                let (g, t) = (m.response(hz, RATE), truth.response(hz, RATE));
                assert!(
                    (g - t).norm() < 0.1 * t.norm().max(0.05),
                    "{hz} Hz: {g:?} vs {t:?} ({m:?})"
                );
            }
            assert!(m.uncertainty < 0.5, "{m:?}");
        }
    }

    #[test]
    fn one_trial_or_an_unchanged_command_identifies_nothing() {
        let truth = plant(3.0, 0.7, 2);
        let mut rng = Rng::new(1);
        let c = command(240, 0.002, 0.0);
        let m = run(&truth, &c, 1e-6, &mut rng);
        let one = [TrialSignals {
            commanded: &c,
            measured: &m,
        }];
        assert!(
            identify(&one, RATE)
                .axes
                .iter()
                .all(|a| *a == Err(Unidentified::TooFewTrials))
        );
        let m2 = run(&truth, &c, 1e-6, &mut rng);
        let same = [
            one[0],
            TrialSignals {
                commanded: &c,
                measured: &m2,
            },
        ];
        assert!(
            identify(&same, RATE)
                .axes
                .iter()
                .all(|a| *a == Err(Unidentified::NotExcited))
        );
    }

    #[test]
    fn noise_alone_is_a_poor_fit() {
        let mut rng = Rng::new(3);
        let c1 = command(240, 0.002, 0.0);
        let c2 = command(240, 0.004, 1.0);
        let noise = |rng: &mut Rng| -> Vec<Vector6<f64>> {
            (0..240).map(|_| Vector6::from_fn(|_, _| 0.01 * rng.normal())).collect()
        };
        let (m1, m2) = (noise(&mut rng), noise(&mut rng));
        let trials = [
            TrialSignals {
                commanded: &c1,
                measured: &m1,
            },
            TrialSignals {
                commanded: &c2,
                measured: &m2,
            },
        ];
        assert!(
            identify(&trials, RATE)
                .axes
                .iter()
                .all(|a| *a == Err(Unidentified::PoorFit))
        );
    }

    #[test]
    fn the_discrete_model_has_unit_static_gain_and_lags_by_its_delay() {
        let m = plant(2.0, 0.7, 5);
        assert!((m.response(0.0, RATE).norm() - 1.0).abs() < 1e-9);
        let step = m.simulate(&[1.0; 600], RATE);
        assert_eq!(step[4], 0.0);
        assert!((step[599] - 1.0).abs() < 1e-6);
    }
}
