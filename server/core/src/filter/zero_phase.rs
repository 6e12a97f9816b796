//! Forward-backward filtering with odd reflected padding.

use super::butterworth::{Butterworth, FilterError};

/// The paper's zero-phase filter; defaults: order 2, 1 Hz, 120 Hz, 120 samples of padding.
#[derive(Debug, Clone, PartialEq)]
pub struct ZeroPhaseFilter {
    pub filter: Butterworth,
    pub padlen: usize,
    zi: Vec<f64>,
}

impl ZeroPhaseFilter {
    pub fn new(order: usize, cutoff_hz: f64, rate_hz: f64, padlen: usize) -> Result<ZeroPhaseFilter, FilterError> {
        let filter = Butterworth::low_pass(order, cutoff_hz, rate_hz)?;
        let degenerate = FilterError::Degenerate { cutoff_hz, rate_hz };
        if !filter.b.iter().chain(&filter.a).all(|v| v.is_finite()) {
            return Err(degenerate);
        }
        let zi = filter.steady_state().ok_or(degenerate)?;
        Ok(ZeroPhaseFilter { filter, padlen, zi })
    }

    /// The paper's filter.
    pub fn paper() -> ZeroPhaseFilter {
        ZeroPhaseFilter::new(2, 1.0, 120.0, 120).expect("valid constants")
    }

    /// Filters `x` with zero phase. Needs more samples than the padding.
    pub fn apply(&self, x: &[f64]) -> Result<Vec<f64>, FilterError> {
        let n = x.len();
        let pad = self.padlen;
        if n <= pad {
            return Err(FilterError::TooShort { len: n, padlen: pad });
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(FilterError::NonFinite(i));
        }
        // Odd extension: 2·x[0] − x[pad..1], x, 2·x[n−1] − x[n−2..n−2−pad].
        let mut ext = Vec::with_capacity(n + 2 * pad);
        ext.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
        ext.extend_from_slice(x);
        ext.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));

        let mut z: Vec<f64> = self.zi.iter().map(|v| v * ext[0]).collect();
        self.filter.run(&mut ext, &mut z);
        ext.reverse();
        let mut z: Vec<f64> = self.zi.iter().map(|v| v * ext[0]).collect();
        self.filter.run(&mut ext, &mut z);
        ext.reverse();
        Ok(ext[pad..pad + n].to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_passes_unchanged_and_short_signals_are_refused() {
        let f = ZeroPhaseFilter::paper();
        let y = f.apply(&[0.25; 300]).unwrap();
        assert!(y.iter().all(|v| (v - 0.25).abs() < 1e-12));
        assert_eq!(
            f.apply(&[0.0; 120]),
            Err(FilterError::TooShort { len: 120, padlen: 120 })
        );
        assert_eq!(f.apply(&[0.0, f64::NAN].repeat(100)), Err(FilterError::NonFinite(1)));
    }
}
