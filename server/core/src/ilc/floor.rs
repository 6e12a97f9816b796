//! The repeatability floor: the error no learning can remove.
//!
//! Repeating one command unchanged gives errors `e⁽ⁱ⁾(j)` that share a
//! repeatable part `ē(j)` (what learning removes) and differ by the
//! non-repeatable part (noise, slowly varying compliance). The floor is the
//! eq. (5) metric of what changes from one trial to the next:
//! `mean over i of e_norm(e⁽ⁱ⁺¹⁾ − e⁽ⁱ⁾) / 2` (von Neumann's successive
//! differences). For independent trials it equals the variance around the
//! mean; a slow drift across trials (supply pressure, warming up), which
//! learning follows, does not inflate it as the spread around the mean would.

use nalgebra::Vector6;

use super::metrics::e_norm;

/// What N repeats of one command showed.
#[derive(Debug, Clone, PartialEq)]
pub struct RepeatabilityFloor {
    /// e_norm of the non-repeatable error.
    pub e_norm: f64,
    /// e_norm of the repeatable error `ē` (what learning can remove).
    pub repeatable_e_norm: f64,
    /// Each repeat's own e_norm.
    pub per_repeat: Vec<f64>,
    /// Samples every repeat has (gaps in any repeat excluded).
    pub samples: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FloorError {
    #[error("{0} repeats; at least 2 are needed")]
    TooFewRepeats(usize),
    #[error("no sample is tracked in every repeat")]
    NoCommonSamples,
}

/// The floor from per-repeat errors; `None` marks a sample without a
/// measurement in that repeat. Repeats may differ in length; samples past
/// the shortest are ignored.
pub fn repeatability_floor(repeats: &[Vec<Option<Vector6<f64>>>]) -> Result<RepeatabilityFloor, FloorError> {
    let n = repeats.len();
    if n < 2 {
        return Err(FloorError::TooFewRepeats(n));
    }
    let len = repeats.iter().map(Vec::len).min().unwrap_or(0);
    let common: Vec<usize> = (0..len).filter(|&j| repeats.iter().all(|r| r[j].is_some())).collect();
    if common.is_empty() {
        return Err(FloorError::NoCommonSamples);
    }
    let at = |r: &Vec<Option<Vector6<f64>>>, j: usize| r[j].expect("common samples are measured in every repeat");
    let mean: Vec<Vector6<f64>> = common
        .iter()
        .map(|&j| repeats.iter().map(|r| at(r, j)).sum::<Vector6<f64>>() / n as f64)
        .collect();
    let per_repeat = repeats
        .iter()
        .map(|r| e_norm(&common.iter().map(|&j| at(r, j)).collect::<Vec<_>>()))
        .collect();
    let successive: f64 = repeats
        .windows(2)
        .map(|w| e_norm(&common.iter().map(|&j| at(&w[1], j) - at(&w[0], j)).collect::<Vec<_>>()) / 2.0)
        .sum();
    Ok(RepeatabilityFloor {
        e_norm: successive / (n - 1) as f64,
        repeatable_e_norm: e_norm(&mean),
        per_repeat,
        samples: common.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::Rng;

    #[test]
    fn the_floor_is_the_noise_and_not_the_repeatable_error() {
        let mut rng = Rng::new(4);
        let sigma = 1e-3;
        let repeats: Vec<Vec<Option<Vector6<f64>>>> = (0..8)
            .map(|_| {
                (0..2000)
                    .map(|j| {
                        let systematic = Vector6::repeat(0.01 * (j as f64 * 0.01).sin());
                        let noise = Vector6::from_fn(|_, _| rng.normal() * sigma);
                        (j % 97 != 5).then_some(systematic + noise)
                    })
                    .collect()
            })
            .collect();
        let f = repeatability_floor(&repeats).unwrap();
        let expected = 6.0 * sigma * sigma;
        assert!((f.e_norm / expected - 1.0).abs() < 0.05, "{} vs {expected}", f.e_norm);
        assert!(f.repeatable_e_norm > 20.0 * f.e_norm, "{f:?}");
        assert_eq!(f.samples, 2000 - 21);
        assert_eq!(repeatability_floor(&repeats[..1]), Err(FloorError::TooFewRepeats(1)));
    }
}
