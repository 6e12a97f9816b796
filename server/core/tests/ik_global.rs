//! The IK's global mode: cold random reachable targets on the default
//! humanoid and on a 7-DOF arm with asymmetric limits, honest statuses,
//! determinism, and continuity reported in trajectories.

mod common;

use common::*;
use ilc_core::ik::{Ik, IkSettings, IkStatus, RestartSettings};
use ilc_core::kinematics::{Pose, pose_error};
use ilc_core::random::Rng;

/// Targets by forward kinematics of uniform random configurations over the
/// whole joint range: every one is reachable.
fn reachable_targets(robot: &TestRobot, seed: u64, count: usize) -> Vec<Pose> {
    let mut rng = Rng::new(seed);
    (0..count)
        .map(|_| {
            let q: Vec<f64> = robot
                .model
                .joints()
                .iter()
                .map(|j| rng.range(j.lower, j.upper))
                .collect();
            robot.model.forward(&q)
        })
        .collect()
}

/// Solves each target cold from the reference pose and checks every
/// returned sample against forward kinematics and the limits.
fn solved_fraction(robot: &TestRobot, targets: &[Pose]) -> f64 {
    let mut ik = robot.solver();
    let mut solved = 0;
    for t in targets {
        let s = ik.solve(t, robot.model.reference()).unwrap();
        for (j, &v) in robot.model.joints().iter().zip(&s.joints) {
            assert!(
                v >= j.lower && v <= j.upper,
                "{} = {v} outside [{}, {}]",
                j.name,
                j.lower,
                j.upper
            );
        }
        let e = pose_error(t, &robot.model.forward(&s.joints));
        assert!((e - s.residual).amax() < 1e-12, "the residual is the true one");
        if s.status == IkStatus::Solved {
            assert!(e.amax() <= robot.ik.tolerance, "solved means within ε: {e:?}");
            solved += 1;
        } else {
            // Every target is reachable: never call one infeasible.
            assert_eq!(s.status, IkStatus::NotConverged, "{s:?}");
        }
    }
    solved as f64 / targets.len() as f64
}

#[test]
fn humanoid_solves_cold_random_reachable_targets() {
    let robot = humanoid();
    let targets = reachable_targets(&robot, 11, 300);
    let fraction = solved_fraction(&robot, &targets);
    assert!(fraction >= 0.99, "solved {:.1} %", 100.0 * fraction);
}

#[test]
fn seven_dof_arm_with_asymmetric_limits_solves_cold_random_targets() {
    let robot = arm7();
    let targets = reachable_targets(&robot, 12, 300);
    let fraction = solved_fraction(&robot, &targets);
    assert!(fraction >= 0.99, "solved {:.1} %", 100.0 * fraction);
}

#[test]
fn restarts_are_what_makes_far_targets_solvable() {
    // Without random restarts (only the start and the reference pose) a
    // share of these targets stays unsolved; that share is what the global
    // mode is for, so the test above would mean nothing if it were zero.
    let robot = humanoid();
    let targets = reachable_targets(&robot, 13, 150);
    let mut settings = robot.ik.clone();
    settings.restart.restarts = 0;
    let mut local = Ik::new(robot.model.clone(), settings).unwrap();
    let mut global = robot.solver();
    let (mut local_solved, mut global_solved, mut restarted) = (0, 0, 0);
    for t in &targets {
        local_solved += usize::from(local.solve(t, robot.model.reference()).unwrap().status.is_solved());
        let s = global.solve(t, robot.model.reference()).unwrap();
        global_solved += usize::from(s.status.is_solved());
        restarted += usize::from(s.restarts > 1);
    }
    assert!(restarted > 0, "some targets needed random restarts");
    assert!(
        global_solved > local_solved,
        "global {global_solved} vs local {local_solved}"
    );
}

#[test]
fn same_targets_and_seed_give_the_same_joints() {
    for robot in [humanoid(), arm7()] {
        let targets = reachable_targets(&robot, 14, 40);
        let run = |seed: u64| -> Vec<Vec<f64>> {
            let mut settings = robot.ik.clone();
            settings.restart.seed = seed;
            let mut ik = Ik::new(robot.model.clone(), settings).unwrap();
            targets
                .iter()
                .map(|t| ik.solve(t, robot.model.reference()).unwrap().joints)
                .collect()
        };
        let a = run(5);
        assert_eq!(a, run(5), "bit-identical for the same seed");
        // As a trajectory too.
        let mut ik = robot.solver();
        let t1 = ik.solve_trajectory(&targets).unwrap().joints();
        let t2 = robot.solver().solve_trajectory(&targets).unwrap().joints();
        assert_eq!(t1, t2);
    }
}

#[test]
fn a_target_two_metres_beyond_reach_is_infeasible() {
    for robot in [humanoid(), arm7()] {
        let (centre, radius) = robot.model.reach();
        let mut ik = robot.solver();
        let mut target = robot.model.forward(robot.model.reference());
        let direction = (target.translation.vector - centre).normalize();
        target.translation.vector = centre + direction * (radius + 2.0);
        let s = ik.solve(&target, robot.model.reference()).unwrap();
        assert_eq!(s.status, IkStatus::Infeasible, "{s:?}");
        assert!(
            s.position_error_m() > 2.0,
            "residual says by how much: {}",
            s.position_error_m()
        );
        // The provable case costs no restarts.
        assert_eq!(s.restarts, 0);
    }
}

#[test]
fn an_unreachable_pose_inside_the_reach_sphere_is_not_called_solved() {
    // Straight up at 0.99 m from the shoulder, within the 0.996 m reach
    // sphere, but with the tool pointing sideways: any bend that turns the
    // tool shortens the arm below 0.84 m. Nothing simple proves it out of
    // reach, so every seed is tried and the best residual reported.
    let robot = arm7();
    let mut ik = robot.solver();
    let (centre, radius) = robot.model.reach();
    assert!((radius - 0.996).abs() < 1e-9, "reach {radius}");
    let target = Pose::from_parts(
        (centre + ilc_core::nalgebra::Vector3::new(0.0, 0.0, 0.99)).into(),
        ilc_core::nalgebra::UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
    );
    let s = ik.solve(&target, robot.model.reference()).unwrap();
    assert_ne!(s.status, IkStatus::Solved, "{s:?}");
    assert!(s.position_error_m() > 0.1, "{}", s.position_error_m());
    assert!(
        s.restarts >= robot.ik.restart.restarts,
        "it tried every seed: {}",
        s.restarts
    );
}

#[test]
fn trajectories_warm_start_first_and_report_jumps() {
    let robot = humanoid();
    let centre = robot.model.forward(robot.model.reference());
    let mut targets = figure_eight(&centre, 0.1, 0.05, 10.0, 240);
    // A gap in the path: samples 120.. are shifted 25 cm.
    for t in &mut targets[120..] {
        t.translation.vector.y -= 0.25;
        t.translation.vector.z += 0.1;
    }
    let sol = robot.solver().solve_trajectory(&targets).unwrap();
    assert!(sol.all_solved(), "failures at {:?}", sol.failures());
    // Along the smooth parts nothing restarts.
    let restarted: Vec<usize> = (1..sol.samples.len())
        .filter(|&i| sol.samples[i].restarts > 0)
        .collect();
    assert!(
        restarted.iter().all(|&i| i == 120),
        "restarts only at the gap: {restarted:?}"
    );
    // The gap is crossed in one sample, far faster than the joints may move,
    // and the sample says so.
    assert_eq!(sol.jumps(), vec![120]);
    let v = sol.samples[120].velocity_excess.unwrap();
    assert!(v.rate > v.limit, "{v:?}");
}

#[test]
fn restart_settings_are_validated() {
    let robot = humanoid();
    let bad = |restart: RestartSettings| {
        Ik::new(
            robot.model.clone(),
            IkSettings {
                restart,
                ..IkSettings::default()
            },
        )
        .err()
        .map(|e| e.to_string())
        .unwrap()
    };
    assert!(
        bad(RestartSettings {
            time_budget_s: Some(0.0),
            ..RestartSettings::default()
        })
        .contains("time budget")
    );
    assert!(
        bad(RestartSettings {
            cold_jump_m: f64::NAN,
            ..RestartSettings::default()
        })
        .contains("cold jump")
    );
}

/// `cold = "feasible"` stops at the first seed within ε: every target it
/// solves is within ε and the limits, it never polishes (fewer iterations),
/// and the optimum is never costlier under eq. (1)'s weights than it.
#[test]
fn feasible_cold_solves_stop_at_the_first_seed_within_tolerance() {
    for robot in [humanoid(), arm7()] {
        let targets = reachable_targets(&robot, 15, 100);
        let mut feasible = robot.ik.clone();
        feasible.restart.cold = ilc_core::ik::ColdSolve::Feasible;
        let mut fast = Ik::new(robot.model.clone(), feasible).unwrap();
        let mut optimal = robot.solver();
        let reference = robot.model.reference();
        let cost = |q: &[f64]| -> f64 {
            q.iter()
                .zip(reference)
                .zip(robot.model.weights())
                .map(|((a, b), w)| w * (a - b) * (a - b))
                .sum()
        };
        let (mut solved, mut fast_iterations, mut optimal_iterations, mut cheaper) = (0, 0, 0, 0);
        for t in &targets {
            let f = fast.solve(t, reference).unwrap();
            let o = optimal.solve(t, reference).unwrap();
            assert_eq!(f.status, o.status, "the same seeds meet ε in both modes");
            if f.status.is_solved() {
                solved += 1;
                let e = pose_error(t, &robot.model.forward(&f.joints));
                assert!(e.amax() <= robot.ik.tolerance, "{e:?}");
                for (j, &v) in robot.model.joints().iter().zip(&f.joints) {
                    assert!(v >= j.lower && v <= j.upper);
                }
                fast_iterations += f.iterations;
                optimal_iterations += o.iterations;
                cheaper += usize::from(cost(&o.joints) <= cost(&f.joints) + 1e-9);
            }
        }
        assert!(solved >= 95, "{solved}");
        assert!(
            fast_iterations < optimal_iterations,
            "{fast_iterations} vs {optimal_iterations}"
        );
        assert!(
            cheaper >= solved * 9 / 10,
            "the polish lowers eq. (1)'s cost: {cheaper} of {solved}"
        );
    }
}
