//! The core's tests build their robots without the config reader
//! (`server/core/tests/common`): here they are checked against what the
//! config reader builds from the same files, so neither drifts.

use crate::common;

use common::*;
use ilc_console::config::load_robot;

#[path = "../server/core/tests/common/mod.rs"]
pub mod core_common;

#[test]
fn the_cores_humanoid_is_the_default_config() {
    let config = humanoid();
    let core = core_common::humanoid();
    same_model(&core.model, &config.model);
    assert_eq!(core.ik, config.ik);
}

#[test]
fn the_cores_seven_dof_arm_is_its_config() {
    let config = load_robot(&repo().join("tests/fixtures/arm7.toml")).unwrap();
    let core = core_common::arm7();
    same_model(&core.model, &config.model);
    assert_eq!(core.ik, config.ik);
}

#[test]
fn the_config_bounds_ik_restarts() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo().join("tests/fixtures/arm7.toml")).unwrap();
    std::fs::copy(repo().join("tests/fixtures/arm7.urdf"), dir.path().join("arm7.urdf")).unwrap();
    std::fs::write(
        dir.path().join("arm7.toml"),
        format!("{text}\n[ik]\nrestarts = 100000\n"),
    )
    .unwrap();
    let err = load_robot(&dir.path().join("arm7.toml")).unwrap_err().to_string();
    assert!(err.contains("restarts") && err.contains("10000"), "{err}");
}

/// Same joints, limits, weights, reference and forward kinematics.
fn same_model(a: &ilc_core::kinematics::RobotModel, b: &ilc_core::kinematics::RobotModel) {
    assert!(a.joint_names().eq(b.joint_names()));
    assert_eq!(a.weights(), b.weights());
    assert_eq!(a.reference(), b.reference());
    assert_eq!(a.lower_limits(), b.lower_limits());
    assert_eq!(a.upper_limits(), b.upper_limits());
    assert_eq!(a.end_effector_link(), b.end_effector_link());
    let mut rng = ilc_core::random::Rng::new(7);
    for _ in 0..20 {
        let q: Vec<f64> = a.joints().iter().map(|j| rng.range(j.lower, j.upper)).collect();
        let (pa, pb) = (a.forward(&q), b.forward(&q));
        assert!((pa.translation.vector - pb.translation.vector).norm() < 1e-12);
        assert!(pa.rotation.angle_to(&pb.rotation) < 1e-12);
    }
}
