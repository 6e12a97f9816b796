//! Zero-phase low-pass filtering of tracking errors (the paper's §III-F).
//!
//! A Butterworth low-pass is run forward and backward over a signal padded at
//! both ends with its odd reflection, starting from steady-state initial
//! conditions. This reproduces SciPy's
//! `filtfilt(b, a, x, padtype="odd", padlen=…)` exactly (to rounding), which
//! the tests check against committed SciPy output.

mod butterworth;
mod zero_phase;

pub use butterworth::{Butterworth, FilterError};
pub use zero_phase::ZeroPhaseFilter;
