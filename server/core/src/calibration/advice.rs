//! Posture advice: which extra postures would identify what the recorded
//! motions could not.

use nalgebra::DMatrix;

use super::solve::Calibration;
use crate::kinematics::RobotModel;

/// A posture worth adding to the data.
#[derive(Debug, Clone, PartialEq)]
pub struct PostureAdvice {
    /// Controlled joints (config order).
    pub joints: Vec<f64>,
    /// Parameters of the combinations this posture would make identifiable.
    pub identifies: Vec<String>,
    /// How strongly it excites them, relative to an average recorded sample
    /// in the best-identified direction (1 = as informative).
    pub strength: f64,
}

/// What the candidate postures can and cannot do for the weak combinations.
#[derive(Debug, Clone, PartialEq)]
pub struct PostureReport {
    pub advice: Vec<PostureAdvice>,
    /// Weak combinations no candidate excites: they cannot be identified
    /// from tool poses at all (a redundancy of the parameterisation), only
    /// reported.
    pub structural: Vec<Vec<String>>,
}

/// Excitation below this (relative) counts as none.
const NEGLIGIBLE: f64 = 1e-4;

/// Picks up to `count` of `candidates` that most excite the calibration's
/// weak combinations, greedily: each pick covers the combinations it
/// excites best, the next pick serves the rest.
pub fn advise_postures(
    model: &RobotModel,
    calibration: &Calibration,
    candidates: &[Vec<f64>],
    count: usize,
) -> PostureReport {
    let layout = &calibration.layout;
    // The weak combinations were found at the nominal model; at the
    // corrected one an exact redundancy would look weakly excited.
    let corrected = super::Corrections::none(model.dof()).apply(model);
    let weak = calibration.discarded.ncols();
    let np = layout.len();
    // A recorded sample's typical contribution to the strongest direction.
    let typical = calibration.largest_singular_value / (calibration.samples_used.max(1) as f64).sqrt();
    let mut rows = DMatrix::zeros(6, np);
    let basis = DMatrix::from_diagonal(&calibration.scale) * &calibration.discarded;
    // excitation[c][k]: candidate c, weak direction k.
    let excitation: Vec<Vec<f64>> = candidates
        .iter()
        .filter(|q| q.len() == model.dof())
        .map(|q| {
            layout.predict_with_jacobian(&corrected, q, &mut rows);
            let e = &rows * &basis;
            (0..weak)
                .map(|k| e.column(k).norm() / typical.max(f64::MIN_POSITIVE))
                .collect()
        })
        .collect();
    let names = |k: usize| -> Vec<String> {
        calibration.weak_directions[k]
            .loadings
            .iter()
            .take(4)
            .map(|&(i, _)| layout.parameters[i].name.clone())
            .collect()
    };
    let fixable: Vec<bool> = (0..weak)
        .map(|k| excitation.iter().any(|e| e[k] > NEGLIGIBLE))
        .collect();
    let structural = (0..weak).filter(|&k| !fixable[k]).map(names).collect();
    let mut open: Vec<usize> = (0..weak).filter(|&k| fixable[k]).collect();
    let mut advice = Vec::new();
    let mut used = vec![false; excitation.len()];
    while advice.len() < count && !open.is_empty() {
        let best = (0..excitation.len())
            .filter(|&c| !used[c])
            .map(|c| (c, open.iter().map(|&k| excitation[c][k].min(1.0)).sum::<f64>()))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((c, score)) = best else { break };
        if score <= NEGLIGIBLE {
            break;
        }
        used[c] = true;
        // The combinations this posture excites at least half as well as any candidate.
        let covered: Vec<usize> = open
            .iter()
            .copied()
            .filter(|&k| {
                let top = excitation.iter().map(|e| e[k]).fold(0.0, f64::max);
                excitation[c][k] >= 0.5 * top
            })
            .collect();
        let mut identifies: Vec<String> = covered.iter().flat_map(|&k| names(k)).collect();
        identifies.sort();
        identifies.dedup();
        advice.push(PostureAdvice {
            joints: candidates
                .iter()
                .filter(|q| q.len() == model.dof())
                .nth(c)
                .cloned()
                .unwrap_or_default(),
            identifies,
            strength: score,
        });
        open.retain(|k| !covered.contains(k));
    }
    PostureReport { advice, structural }
}
