//! Learning sessions on the simulated humanoid: the paper's results, the
//! second law, joint limits, determinism and mocap gaps.

use crate::common;

use common::*;
use ilc_console::cli::learn::load_task;
use ilc_console::clock::FreeRunning;
use ilc_console::config::load_simulation;
use ilc_console::control::ExecOptions;
use ilc_console::learning::{FilterSettings, Learner, LearnerSettings, run_headless};
use ilc_console::sim::{Scenario, SimConfig, simulate};
use ilc_core::ilc::{Gain, LawKind, StopRule};

fn settings(law: LawKind, max_trials: usize) -> LearnerSettings {
    LearnerSettings {
        law,
        gain: Gain::uniform(law.default_gain()).unwrap(),
        filter: FilterSettings::default(),
        stop: StopRule {
            patience: 3,
            max_trials,
            min_relative_improvement: 0.0,
            floor: None,
        },
        max_gap_fraction: 0.05,
    }
}

struct Outcome {
    e_norms: Vec<f64>,
    best: f64,
}

impl Outcome {
    fn reduction_within(&self, trials: usize) -> f64 {
        let best = self.e_norms[..trials.min(self.e_norms.len())]
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        self.e_norms[0] / best
    }
}

/// A whole headless session on the simulated humanoid (seed 1).
fn run_session(
    robot: &ilc_console::config::LoadedRobot,
    task: &str,
    scenario: Scenario,
    law: LawKind,
    max_trials: usize,
    tweak: impl FnOnce(&mut SimConfig),
) -> Learner {
    let mut sim = load_simulation(&robot.path).unwrap();
    let (reference, payload) = load_task(robot, task, 120.0).unwrap();
    sim.payload_kg = payload;
    tweak(&mut sim);
    let mut session = Learner::new(robot.solver(), reference, settings(law, max_trials)).unwrap();
    let (mut link, mut mocap) = simulate(&robot.model, &sim, scenario, 1, 1.0 / 120.0);
    run_headless(
        &mut session,
        &mut link,
        &mut mocap,
        &mut FreeRunning,
        &ExecOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    session
}

fn learn(
    task: &str,
    scenario: Scenario,
    law: LawKind,
    max_trials: usize,
    tweak: impl FnOnce(&mut SimConfig),
) -> Outcome {
    let session = run_session(&humanoid(), task, scenario, law, max_trials, tweak);
    let e_norms: Vec<f64> = session.trials().iter().map(|t| t.metrics.unwrap().e_norm).collect();
    Outcome {
        best: session.best().unwrap().1,
        e_norms,
    }
}

#[test]
fn reproduces_the_papers_results_and_the_second_law_needs_a_third_of_the_trials() {
    // (task, scenario, paper's reduction, paper's trials)
    let cases = [
        ("lemniscate", Scenario::Identified, 1000.0, 18),
        ("glass", Scenario::Identified, 100.0, 8),
        ("glass", Scenario::PotMiscalibration, 70.0, 9),
    ];
    let mut finals = Vec::new();
    for (task, scenario, reduction, trials) in cases {
        let paper = learn(task, scenario, LawKind::Paper, 30, |_| {});
        let first = paper.e_norms[0];
        assert!(
            (1e-2..1.5e-1).contains(&first),
            "{task}/{scenario:?}: trial 1 e_norm {first:e} is not paper-like"
        );
        assert!(
            paper.reduction_within(trials) >= reduction,
            "{task}/{scenario:?}: paper law {:?}",
            paper.e_norms
        );
        let secant = learn(task, scenario, LawKind::Secant, 30, |_| {});
        assert_eq!(secant.e_norms[0], first, "same robot and seed, same first trial");
        let third = trials / 3;
        assert!(
            secant.reduction_within(third) >= reduction,
            "{task}/{scenario:?}: secant within {third}: {:?}",
            secant.e_norms
        );
        finals.push((paper.best, secant.best));
    }
    // Reaching out deflects the arm more, so the glass task ends higher.
    assert!(
        finals[1].0 > finals[0].0,
        "paper law: glass {:e} vs writing {:e}",
        finals[1].0,
        finals[0].0
    );
    assert!(
        finals[1].1 > finals[0].1,
        "secant law: glass {:e} vs writing {:e}",
        finals[1].1,
        finals[0].1
    );
}

#[test]
fn sessions_replay_exactly_from_their_seed() {
    let a = learn("glass", Scenario::Identified, LawKind::Paper, 3, |_| {});
    let b = learn("glass", Scenario::Identified, LawKind::Paper, 3, |_| {});
    assert_eq!(a.e_norms, b.e_norms);
    assert_eq!(a.e_norms.len(), 3);
    // The first trials shrink by about (1 − γ)² each.
    for w in a.e_norms.windows(2) {
        let ratio = w[1] / w[0];
        assert!((0.35..0.65).contains(&ratio), "{:?}", a.e_norms);
    }
}

#[test]
fn mocap_dropouts_are_counted_and_heavy_gaps_are_not_learned_from() {
    let session = run_session(&humanoid(), "glass", Scenario::Identified, LawKind::Paper, 2, |sim| {
        sim.mocap.dropout_probability = 0.2
    });
    let t = &session.trials()[0];
    assert!(t.mocap_gap_fraction > 0.05, "gap fraction {}", t.mocap_gap_fraction);
    assert!(
        !t.learned_from,
        "a trial with that many gaps must not teach the learner"
    );
    assert!(t.metrics.is_some(), "it is still evaluated");
}

#[test]
fn learning_converges_with_joints_held_at_their_limits() {
    // §V-C: operating limits that pin the shoulder abduction and the waist
    // yaw at a bound for the whole task; the other joints take over.
    let mut robot = humanoid();
    for (name, lo, hi) in [("j21_r_shoulder_abd", 0.25, 1.8), ("j06_waist_yaw", -0.5, -0.02)] {
        let k = robot.model.joint_index(name).unwrap();
        robot.model.set_limits(k, lo, hi).unwrap();
    }
    let session = run_session(&robot, "glass", Scenario::Identified, LawKind::Paper, 12, |_| {});
    let k = robot.model.joint_index("j21_r_shoulder_abd").unwrap();
    let w = robot.model.joint_index("j06_waist_yaw").unwrap();
    let (best, e_best) = session.best().unwrap();
    let command = session.command(best).unwrap();
    let pinned = command.iter().filter(|q| q[k] == 0.25).count();
    assert!(
        pinned > command.len() * 9 / 10,
        "shoulder at its bound in {pinned} of {} samples",
        command.len()
    );
    assert!(
        command.iter().all(|q| q[w] <= -0.02),
        "waist yaw within its operating limit"
    );
    let e1 = session.trials()[0].metrics.unwrap().e_norm;
    assert!(e1 / e_best >= 100.0, "reduction {}", e1 / e_best);
}
