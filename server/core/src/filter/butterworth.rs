//! Digital Butterworth low-pass design by the bilinear transform.

use std::f64::consts::PI;

use nalgebra::Complex;

/// Why a filter could not be designed or applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    #[error("filter order must be between 1 and 8, got {0}")]
    BadOrder(usize),
    #[error("cutoff must be > 0 and below the Nyquist frequency {nyquist_hz} Hz, got {cutoff_hz} Hz")]
    BadCutoff { cutoff_hz: f64, nyquist_hz: f64 },
    #[error("sample rate must be finite and > 0, got {0}")]
    BadRate(f64),
    #[error(
        "signal has {len} samples but zero-phase filtering with {padlen} samples of padding needs more than {padlen}"
    )]
    TooShort { len: usize, padlen: usize },
    #[error("signal contains a non-finite value at sample {0}")]
    NonFinite(usize),
    /// The design is numerically degenerate (a cutoff far below the rate
    /// puts the poles on the unit circle in double precision).
    #[error("a {cutoff_hz} Hz cutoff at {rate_hz} Hz gives a numerically degenerate filter; raise the cutoff")]
    Degenerate { cutoff_hz: f64, rate_hz: f64 },
}

/// A low-pass Butterworth filter `H(z) = B(z)/A(z)` with `a[0] = 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct Butterworth {
    pub b: Vec<f64>,
    pub a: Vec<f64>,
}

fn poly(roots: &[Complex<f64>]) -> Vec<Complex<f64>> {
    let mut c = vec![Complex::new(1.0, 0.0)];
    for r in roots {
        let mut next = vec![Complex::new(0.0, 0.0); c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i] += ci;
            next[i + 1] -= ci * r;
        }
        c = next;
    }
    c
}

impl Butterworth {
    /// Designs an `order`-pole low-pass with `cutoff_hz` at `rate_hz`, as
    /// SciPy's `butter(order, cutoff_hz, fs=rate_hz)` does: analog prototype,
    /// frequency pre-warping, bilinear transform.
    pub fn low_pass(order: usize, cutoff_hz: f64, rate_hz: f64) -> Result<Butterworth, FilterError> {
        if !(1..=8).contains(&order) {
            return Err(FilterError::BadOrder(order));
        }
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(FilterError::BadRate(rate_hz));
        }
        let nyquist_hz = rate_hz / 2.0;
        if !(cutoff_hz > 0.0 && cutoff_hz < nyquist_hz) {
            return Err(FilterError::BadCutoff { cutoff_hz, nyquist_hz });
        }
        // Normalised to Nyquist, then pre-warped with fs = 2 as SciPy does.
        let wn = cutoff_hz / nyquist_hz;
        let fs = 2.0;
        let warped = 2.0 * fs * (PI * wn / fs).tan();
        let n = order as i64;
        let poles: Vec<Complex<f64>> = (-n + 1..n)
            .step_by(2)
            .map(|m| -Complex::new(0.0, PI * m as f64 / (2.0 * n as f64)).exp() * warped)
            .collect();
        let gain = warped.powi(order as i32);
        let fs2 = 2.0 * fs;
        let z_poles: Vec<Complex<f64>> = poles.iter().map(|p| (fs2 + p) / (fs2 - p)).collect();
        let z_zeros = vec![Complex::new(-1.0, 0.0); order];
        let denom: Complex<f64> = poles.iter().map(|p| fs2 - p).product();
        let k = gain * (Complex::new(1.0, 0.0) / denom).re;
        let b = poly(&z_zeros).iter().map(|c| k * c.re).collect();
        let a = poly(&z_poles).iter().map(|c| c.re).collect();
        Ok(Butterworth { b, a })
    }

    /// Steady-state initial conditions for a unit step (SciPy's `lfilter_zi`);
    /// `None` when the design is degenerate (no unique steady state).
    pub fn steady_state(&self) -> Option<Vec<f64>> {
        let n = self.a.len();
        let m = n - 1;
        // (I − companion(a)ᵀ) zi = b[1:] − a[1:]·b[0]
        let mut mat = nalgebra::DMatrix::<f64>::identity(m, m);
        for i in 0..m {
            // companion first row is −a[1:]; its transpose puts it in column 0.
            mat[(i, 0)] += self.a[i + 1];
            if i + 1 < m {
                mat[(i, i + 1)] -= 1.0;
            }
        }
        let rhs = nalgebra::DVector::from_iterator(m, (1..n).map(|i| self.b[i] - self.a[i] * self.b[0]));
        let zi = mat.lu().solve(&rhs)?;
        zi.iter().all(|v| v.is_finite()).then(|| zi.as_slice().to_vec())
    }

    /// Direct form II transposed, in place, starting from state `z`.
    pub(crate) fn run(&self, x: &mut [f64], z: &mut [f64]) {
        let m = z.len();
        for v in x.iter_mut() {
            let input = *v;
            let y = self.b[0] * input + z[0];
            for i in 0..m {
                let next = if i + 1 < m { z[i + 1] } else { 0.0 };
                z[i] = self.b[i + 1] * input + next - self.a[i + 1] * y;
            }
            *v = y;
        }
    }
}
