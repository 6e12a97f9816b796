//! Inverse kinematics: round trips, limits, velocity limits, failures, bad input.

mod common;

use common::*;
use ilc_core::ik::{ActiveConstraint, Ik, IkError, IkSettings, IkStatus};
use ilc_core::kinematics::{pose_error, pose_from_xyz_quat};
use ilc_core::random::Rng;

fn within_limits(robot: &TestRobot, q: &[f64]) -> bool {
    robot
        .model
        .joints()
        .iter()
        .zip(q)
        .all(|(j, &v)| v >= j.lower && v <= j.upper)
}

#[test]
fn round_trip_recovers_random_poses_within_tolerance() {
    let robot = humanoid();
    let mut ik = robot.solver();
    let eps = robot.ik.tolerance;
    let mut rng = Rng::new(3);
    let mut solved = 0;
    for _ in 0..60 {
        let q = random_config(&robot.model, &mut rng, 0.5);
        let target = robot.model.forward(&q);
        let s = ik.solve(&target, robot.model.reference()).unwrap();
        assert!(within_limits(&robot, &s.joints));
        assert_eq!(s.status, IkStatus::Solved, "{s:?}");
        // The reported residual is the true one.
        let e = pose_error(&target, &robot.model.forward(&s.joints));
        assert!((e - s.residual).amax() < 1e-15);
        assert!(e.amax() <= eps, "residual {e:?}");
        solved += 1;
    }
    assert_eq!(solved, 60);
}

#[test]
fn optimum_on_a_joint_bound_is_found_and_reported() {
    let robot = humanoid();
    let mut model = robot.model.clone();
    let elbow = model.joint_index("j23_r_elbow").unwrap();
    // The reference elbow angle (1.5) lies below the new lower limit, so the
    // cost pulls the elbow onto the bound while other joints reach the target.
    model.set_limits(elbow, 1.6, 2.4).unwrap();
    let target = robot.model.forward(robot.model.reference());
    let mut ik = Ik::new(model, robot.ik.clone()).unwrap();
    let s = ik.solve(&target, robot.model.reference()).unwrap();
    assert_eq!(s.status, IkStatus::Solved, "{s:?}");
    assert_eq!(s.joints[elbow], 1.6, "elbow must sit exactly on its bound");
    assert!(
        s.active.contains(&ActiveConstraint::LowerLimit { joint: elbow }),
        "{:?}",
        s.active
    );
    assert!(s.residual.amax() <= robot.ik.tolerance);
}

#[test]
fn trajectory_is_continuous_and_never_leaves_the_limits() {
    let robot = humanoid();
    let mut ik = robot.solver();
    let centre = robot.model.forward(robot.model.reference());
    let targets = figure_eight(&centre, 0.15, 0.08, 10.0, 1200);
    let sol = ik.solve_trajectory(&targets).unwrap();
    assert!(sol.all_solved(), "failures {:?}", sol.failures());
    assert!(sol.max_residual() <= robot.ik.tolerance);
    let mut max_step: f64 = 0.0;
    for w in sol.samples.windows(2) {
        assert!(within_limits(&robot, &w[1].joints));
        for (a, b) in w[0].joints.iter().zip(&w[1].joints) {
            max_step = max_step.max((a - b).abs());
        }
    }
    // 10 s figure eight: no joint jumps by more than a few mrad per 1/120 s (no branch flips).
    assert!(max_step < 0.01, "largest step {max_step}");
    // Most samples pass the hot start; Clarabel still solves the rest.
    let clarabel: u32 = sol.samples.iter().map(|s| s.clarabel_solves).sum();
    assert!(
        clarabel > 0 && (clarabel as usize) < sol.samples.len() / 2,
        "clarabel solves {clarabel}"
    );
}

#[test]
fn hot_start_and_plain_clarabel_agree() {
    let robot = humanoid();
    let centre = robot.model.forward(robot.model.reference());
    let targets = figure_eight(&centre, 0.15, 0.08, 10.0, 240);
    let hot = robot.solver().solve_trajectory(&targets).unwrap();
    let cold_settings = IkSettings {
        hot_start: false,
        ..robot.ik.clone()
    };
    let cold = Ik::new(robot.model.clone(), cold_settings)
        .unwrap()
        .solve_trajectory(&targets)
        .unwrap();
    assert!(cold.samples.iter().all(|s| s.clarabel_solves == s.iterations));
    for (h, c) in hot.samples.iter().zip(&cold.samples) {
        for (a, b) in h.joints.iter().zip(&c.joints) {
            assert!((a - b).abs() < 1e-6, "hot {a} vs clarabel {b}");
        }
    }
}

#[test]
fn velocity_limits_hold_along_a_fast_trajectory() {
    let robot = humanoid();
    let centre = robot.model.forward(robot.model.reference());
    // A 1 s figure eight is far faster than the arm may move.
    let targets = figure_eight(&centre, 0.25, 0.1, 1.0, 120);
    let free = robot.solver().solve_trajectory(&targets).unwrap();
    let limits: Vec<f64> = robot.model.joints().iter().map(|j| j.velocity_limit.unwrap()).collect();
    let dt = 1.0 / 120.0;
    let exceeds = free.samples.windows(2).any(|w| {
        w[0].joints
            .iter()
            .zip(&w[1].joints)
            .zip(&limits)
            .any(|((a, b), v)| (b - a).abs() > v * dt)
    });
    assert!(
        exceeds,
        "the unconstrained solution should exceed the limits for this test to mean anything"
    );

    let settings = IkSettings {
        velocity_limits: Some(limits.clone()),
        ..robot.ik.clone()
    };
    let sol = Ik::new(robot.model.clone(), settings)
        .unwrap()
        .solve_trajectory(&targets)
        .unwrap();
    for w in sol.samples.windows(2) {
        for ((a, b), v) in w[0].joints.iter().zip(&w[1].joints).zip(&limits) {
            assert!((b - a).abs() <= v * dt + 1e-12, "step {} > {}", (b - a).abs(), v * dt);
        }
    }
    // Where the limits bind, the sample says so instead of pretending.
    let velocity_active = sol
        .samples
        .iter()
        .filter(|s| s.active.iter().any(|a| matches!(a, ActiveConstraint::Velocity { .. })));
    assert!(velocity_active.count() > 0);
    for s in sol.samples.iter().filter(|s| !s.status.is_solved()) {
        assert!(s.residual.amax() > robot.ik.tolerance);
    }
}

#[test]
fn unreachable_targets_are_reported_per_sample() {
    let robot = humanoid();
    let mut ik = robot.solver();
    let centre = robot.model.forward(robot.model.reference());
    let mut targets = figure_eight(&centre, 0.1, 0.05, 10.0, 60);
    // Samples 20..25 ask for a point 1.5 m in front of the robot.
    for t in &mut targets[20..25] {
        t.translation.vector.x += 1.5;
    }
    let sol = ik.solve_trajectory(&targets).unwrap();
    let failures = sol.failures();
    assert_eq!(failures, (20..25).collect::<Vec<_>>());
    for &i in &failures {
        let s = &sol.samples[i];
        assert_eq!(s.status, IkStatus::Infeasible, "{s:?}");
        assert!(
            s.position_error_m() > 0.5,
            "residual says by how much: {}",
            s.position_error_m()
        );
        assert!(within_limits(&robot, &s.joints));
    }
    // The trajectory recovers once the targets are reachable again.
    assert!(sol.samples[25..].iter().all(|s| s.status.is_solved()));
}

#[test]
fn bad_inputs_get_clear_errors() {
    let robot = humanoid();
    let mut ik = robot.solver();
    let mut target = robot.model.forward(robot.model.reference());
    target.translation.vector.x = f64::NAN;
    assert_eq!(
        ik.solve(&target, robot.model.reference()).unwrap_err(),
        IkError::NonFiniteTarget { index: 0 }
    );
    assert_eq!(
        ik.solve_trajectory(&[robot.model.forward(robot.model.reference()), target])
            .unwrap_err(),
        IkError::NonFiniteTarget { index: 1 }
    );
    assert_eq!(
        ik.solve(&robot.model.forward(&[0.0; 15]), &[0.0; 3]).unwrap_err(),
        IkError::JointCount { expected: 15, got: 3 }
    );
    assert!(pose_from_xyz_quat([0.5, 0.0, 1.0], [0.0, 0.0, 0.5, 0.5]).is_err());

    let bad = |s: IkSettings| Ik::new(robot.model.clone(), s).err().map(|e| e.to_string()).unwrap();
    assert!(
        bad(IkSettings {
            tolerance: 0.0,
            ..IkSettings::default()
        })
        .contains("tolerance")
    );
    assert!(
        bad(IkSettings {
            tolerance: f64::NAN,
            ..IkSettings::default()
        })
        .contains("tolerance")
    );
    assert!(
        bad(IkSettings {
            velocity_limits: Some(vec![1.0; 3]),
            ..IkSettings::default()
        })
        .contains("expected 15")
    );
    assert!(
        bad(IkSettings {
            velocity_limits: Some(vec![0.0; 15]),
            ..IkSettings::default()
        })
        .contains("> 0")
    );
}
