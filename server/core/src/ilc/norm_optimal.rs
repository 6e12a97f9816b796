//! Norm-optimal ILC (Amann, Owens and Rogers) on one axis's identified
//! model, lifted: the next change of command minimises
//! `‖e − G·Δu‖² + w·‖Δu‖²` over the whole trial, where `G` is the lower
//! triangular Toeplitz matrix of the model's impulse response. The answer,
//! `Δu = (GᵀG + w·I)⁻¹·Gᵀ·e`, is non-causal (it uses the whole error of
//! the trial just run), which trial-domain learning allows, and it has the
//! servo's lag and delay built in. On its own model it contracts at every
//! frequency (`convergence::Operator::NormOptimal`); `w` buys robustness to
//! the model's error.

use nalgebra::{DMatrix, DVector};

use super::dynamics::AxisModel;

/// Samples one lifted step handles at most (a 10 s trial at 120 Hz): the
/// solve is O(n³).
pub const MAX_LIFTED_SAMPLES: usize = 1200;

/// Why no step was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NormOptimalError {
    #[error("the trial has {0} samples; the lifted law handles at most {MAX_LIFTED_SAMPLES}")]
    TooLong(usize),
    #[error("the weight must be positive and finite")]
    BadWeight,
    #[error("the lifted system could not be factored")]
    Singular,
}

/// The change of command for one axis that best cancels `error` (the error
/// of the trial just run, `X_ref ⊖ X_act` on this axis) on `model`.
pub fn step(model: &AxisModel, error: &[f64], weight: f64, rate_hz: f64) -> Result<Vec<f64>, NormOptimalError> {
    let n = error.len();
    if n > MAX_LIFTED_SAMPLES {
        return Err(NormOptimalError::TooLong(n));
    }
    if !(weight.is_finite() && weight > 0.0) {
        return Err(NormOptimalError::BadWeight);
    }
    let h = model.impulse(n, rate_hz);
    let g = DMatrix::from_fn(n, n, |i, j| if i >= j { h[i - j] } else { 0.0 });
    let gt = g.transpose();
    let lhs = &gt * &g + DMatrix::identity(n, n) * weight;
    let rhs = &gt * DVector::from_column_slice(error);
    let chol = lhs.cholesky().ok_or(NormOptimalError::Singular)?;
    Ok(chol.solve(&rhs).iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::ZeroPhaseFilter;

    const RATE: f64 = 120.0;

    fn servo(natural_hz: f64, delay_samples: usize) -> AxisModel {
        AxisModel {
            gain: 1.0,
            natural_hz,
            damping: 0.7,
            delay_samples,
            fit: 1.0,
            uncertainty: 0.0,
        }
    }

    fn rms(x: &[f64]) -> f64 {
        (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
    }

    /// A repeatable error to cancel: what the kinematic model gets wrong
    /// along a 3 s path (smooth, a few centimetres). It rises from zero
    /// after 0.2 s: a trial starts where the robot was placed before it,
    /// and no law can act within the servo's delay.
    fn disturbance(n: usize) -> Vec<f64> {
        use std::f64::consts::PI;
        (0..n)
            .map(|t| {
                let s = t as f64 / RATE;
                let rise = if s < 0.2 {
                    0.0
                } else {
                    (PI * ((s - 0.2) / 0.6).min(0.5)).sin().powi(2)
                };
                rise * (0.02 * (2.0 * PI * 0.5 * s).sin() + 0.01 * (2.0 * PI * 1.3 * s).cos())
            })
            .collect()
    }

    /// Trials of `law` on `plant`: the error's RMS after each.
    fn learn(plant: &AxisModel, mut law: impl FnMut(&[f64]) -> Vec<f64>, trials: usize) -> Vec<f64> {
        let r = disturbance(360);
        let mut u = vec![0.0; r.len()];
        let mut out = Vec::new();
        for _ in 0..trials {
            let y = plant.simulate(&u, RATE);
            let e: Vec<f64> = r.iter().zip(&y).map(|(r, y)| r - y).collect();
            out.push(rms(&e));
            let du = law(&e);
            u.iter_mut().zip(&du).for_each(|(u, d)| *u += d);
        }
        out
    }

    #[test]
    fn on_a_slow_servo_it_reaches_a_thousandth_in_six_trials_where_the_paper_law_stalls() {
        let plant = servo(1.5, 6);
        let no = learn(&plant, |e| step(&plant, e, 1e-4, RATE).unwrap(), 7);
        assert!(no[6] < no[0] * 1e-3, "{no:?}");
        // Never above twice its best.
        let best = no.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(no.iter().skip(1).all(|&v| v <= 2.0 * no[0].max(best)), "{no:?}");
        let filter = ZeroPhaseFilter::paper();
        let paper = learn(
            &plant,
            |e| filter.apply(e).unwrap().iter().map(|v| 0.3 * v).collect(),
            7,
        );
        assert!(paper[6] > no[6] * 100.0, "paper {paper:?} vs norm-optimal {no:?}");
    }

    #[test]
    fn a_model_thirty_percent_slow_still_converges_monotonically() {
        let plant = servo(1.5, 6);
        let model = servo(1.05, 5);
        let e = learn(&plant, |e| step(&model, e, 1e-2, RATE).unwrap(), 12);
        assert!(e.windows(2).all(|w| w[1] <= w[0] * 1.001), "{e:?}");
        assert!(e[11] < e[0] * 0.05, "{e:?}");
    }

    #[test]
    fn bounds_are_refused() {
        let m = servo(2.0, 0);
        assert_eq!(step(&m, &[0.0; 1201], 1.0, RATE), Err(NormOptimalError::TooLong(1201)));
        assert_eq!(step(&m, &[0.0; 10], 0.0, RATE), Err(NormOptimalError::BadWeight));
    }
}
