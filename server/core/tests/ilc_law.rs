//! The learning laws on linear plants, where convergence can be computed exactly.

use ilc_core::filter::ZeroPhaseFilter;
use ilc_core::ilc::{Gain, GainError, LawKind, Learner, compose};
use ilc_core::kinematics::{Pose, pose_from_xyz_rpy};
use ilc_core::nalgebra::{Matrix6, Vector6};
use ilc_core::random::Rng;

fn reference(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|j| pose_from_xyz_rpy([0.5, 0.1 * (j as f64 * 0.01).sin(), 1.2], [0.0, 1.0, 0.1]))
        .collect()
}

/// A linear plant in offset coordinates: `a = G·d + c(j)`, i.e. the tool ends
/// at `X_ref ⊕ (G·d + c)` when asked for `X_ref ⊕ d`.
fn run_plant(
    reference: &[Pose],
    offsets: &[Vector6<f64>],
    g: &Matrix6<f64>,
    c: &dyn Fn(usize) -> Vector6<f64>,
) -> Vec<Pose> {
    reference
        .iter()
        .zip(offsets)
        .enumerate()
        .map(|(j, (r, d))| compose(r, &(g * d + c(j))))
        .collect()
}

#[test]
fn paper_law_contracts_by_one_minus_gamma_g_per_trial() {
    // Constant disturbance per axis and G = g·I: the filter passes constants
    // exactly, so e^i = (1 − γg)^(i−1)·e¹ and e_norm^i = (1 − γg)^(2(i−1))·e_norm¹.
    // Rotations are kept small so the rotation-vector algebra stays linear.
    let n = 600;
    let r = reference(n);
    let g = 0.9;
    let gamma = 0.3;
    let c = Vector6::new(0.02, -0.01, 0.005, 1e-4, -2e-4, 1e-4);
    let mut learner = Learner::new(
        r.clone(),
        LawKind::Paper,
        Gain::uniform(gamma).unwrap(),
        Some(ZeroPhaseFilter::paper()),
    )
    .unwrap();
    let gm = Matrix6::identity() * g;
    let mut first = None;
    for i in 1..=10 {
        let measured = run_plant(&r, learner.offsets(), &gm, &|_| c);
        let update = learner.update(&measured).unwrap();
        let e1 = *first.get_or_insert(update.metrics.e_norm);
        let predicted = e1 * (1.0 - gamma * g).powi(2 * (i - 1));
        let rel = (update.metrics.e_norm - predicted).abs() / predicted;
        assert!(
            rel < 1e-6,
            "trial {i}: e_norm {} vs predicted {predicted} (rel {rel:e})",
            update.metrics.e_norm
        );
    }
}

#[test]
fn secant_law_identifies_g_and_cancels_the_error() {
    // A full-rank G away from identity and a disturbance that varies over the
    // trajectory. Without a filter the plant is exactly linear in d, so after
    // two trials Ĝ = G (up to the ridge) and the third trial's error collapses.
    let n = 600;
    let r = reference(n);
    let mut rng = Rng::new(5);
    let mut g = Matrix6::identity();
    for v in g.iter_mut() {
        *v += 0.08 * rng.normal();
    }
    let c = |j: usize| {
        let t = j as f64 / 120.0;
        let w = 2.0 * std::f64::consts::PI;
        Vector6::new(
            0.02 * (w * 0.4 * t).sin(),
            0.01 * (w * 0.6 * t).cos(),
            0.004 * (w * 0.8 * t + 0.3).sin(),
            1e-3 * (w * 0.2 * t).cos(),
            2e-3 * (w * 1.0 * t).sin(),
            1e-3 * (w * 0.3 * t + 1.0).sin(),
        )
    };
    let mut paper = Learner::new(r.clone(), LawKind::Paper, Gain::uniform(1.0).unwrap(), None).unwrap();
    let mut secant = Learner::new(r.clone(), LawKind::Secant, Gain::uniform(1.0).unwrap(), None).unwrap();
    let mut e_paper = vec![];
    let mut e_secant = vec![];
    for _ in 0..4 {
        e_paper.push(
            paper
                .update(&run_plant(&r, paper.offsets(), &g, &c))
                .unwrap()
                .metrics
                .e_norm,
        );
        let u = secant.update(&run_plant(&r, secant.offsets(), &g, &c)).unwrap();
        e_secant.push(u.metrics.e_norm);
        if let Some(ghat) = u.model_gain.filter(|_| e_secant.len() >= 3) {
            assert!((ghat - g).amax() < 0.02, "Ĝ {ghat} vs G {g}");
        }
    }
    // Trial 1 is shared, trial 2 is the same step (Ĝ = I); from trial 3 on the
    // secant law is far ahead of a full step with the paper's law.
    assert!((e_paper[0] - e_secant[0]).abs() < 1e-15);
    assert!((e_paper[1] - e_secant[1]).abs() / e_paper[1] < 1e-12);
    assert!(
        e_secant[3] < 1e-3 * e_paper[3],
        "secant {e_secant:?} vs paper {e_paper:?}"
    );
}

#[test]
fn gains_out_of_range_are_refused() {
    for bad in [0.0, -0.1, 1.01, f64::NAN] {
        assert!(
            matches!(Gain::uniform(bad), Err(GainError::OutOfRange { index: 1, .. })),
            "{bad}"
        );
    }
    assert_eq!(Gain::from_slice(&[0.3, 0.3]), Err(GainError::Count(2)));
    assert!(matches!(
        Gain::from_slice(&[0.3, 0.3, 0.3, 0.3, 0.3, 2.0]),
        Err(GainError::OutOfRange { index: 6, .. })
    ));
    assert_eq!(Gain::from_slice(&[1.0]).unwrap().values(), [1.0; 6]);
}

#[test]
fn learner_refuses_trials_of_the_wrong_length() {
    let r = reference(300);
    let mut learner = Learner::new(
        r.clone(),
        LawKind::Paper,
        Gain::uniform(0.3).unwrap(),
        Some(ZeroPhaseFilter::paper()),
    )
    .unwrap();
    assert!(learner.update(&r[..200]).is_err());
    // Too short for the padding: a clear filter error, and nothing learned.
    let mut short = Learner::new(
        r[..100].to_vec(),
        LawKind::Paper,
        Gain::uniform(0.3).unwrap(),
        Some(ZeroPhaseFilter::paper()),
    )
    .unwrap();
    let err = short.update(&r[..100]).unwrap_err().to_string();
    assert!(err.contains("needs more than 120"), "{err}");
    assert_eq!(short.trials(), 0);
}
