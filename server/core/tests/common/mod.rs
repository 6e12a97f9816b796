//! Helpers shared by the core's tests: the robots they run on, built from
//! URDF through the core's own API (no console, no config reader).
//!
//! The specs below are the default robot's and the 7-DOF fixture's configs
//! (`config/humanoid.toml`, `tests/fixtures/arm7.toml`) written out; the
//! console's integration tests check that they equal what the config reader
//! builds, so the two cannot drift apart.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::PathBuf;

use ilc_core::ik::{Ik, IkSettings};
use ilc_core::kinematics::{ModelSpec, Pose, RobotModel, pose_from_xyz_rpy};
use ilc_core::random::Rng;

/// The repository root. This crate lives in `server/core`; this file is
/// also compiled into the console's tests, from the root.
pub fn repo() -> PathBuf {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    if here.join("server/core").is_dir() {
        here
    } else {
        here.join("../..")
    }
}

/// This crate's own test fixtures.
pub fn fixture(name: &str) -> PathBuf {
    repo().join("server/core/tests/fixtures").join(name)
}

/// A robot as the tests use it: the model and the IK settings.
pub struct TestRobot {
    pub model: RobotModel,
    pub ik: IkSettings,
}

impl TestRobot {
    pub fn solver(&self) -> Ik {
        Ik::new(self.model.clone(), self.ik.clone()).expect("valid settings")
    }
}

/// The default humanoid's model spec (`config/humanoid.toml`).
pub fn humanoid_spec() -> ModelSpec {
    let joints = [
        "j01_hip_pitch",
        "j02_hip_roll",
        "j03_hip_yaw",
        "j04_waist_pitch",
        "j05_waist_roll",
        "j06_waist_yaw",
        "j07_torso_pitch",
        "j19_r_clavicle",
        "j20_r_shoulder_flex",
        "j21_r_shoulder_abd",
        "j22_r_humeral_rot",
        "j23_r_elbow",
        "j24_r_forearm_rot",
        "j25_r_wrist_pitch",
        "j26_r_wrist_roll",
    ];
    ModelSpec {
        controlled_joints: joints.iter().map(|s| s.to_string()).collect(),
        end_effector_link: "r_hand".into(),
        link_from_tool: pose_from_xyz_rpy([0.0, 0.0, -0.14], [std::f64::consts::PI, 0.0, 0.0]),
        weights: (0..15).map(|i| if i < 7 { 10.0 } else { 1.0 }).collect(),
        reference: HashMap::from([
            ("j20_r_shoulder_flex".to_string(), 0.35),
            ("j21_r_shoulder_abd".to_string(), 0.1),
            ("j23_r_elbow".to_string(), 1.5),
        ]),
    }
}

/// The humanoid's `[ik]` section.
pub fn humanoid_ik() -> IkSettings {
    IkSettings {
        tolerance: 1e-5,
        max_iterations: 50,
        trust_region: 0.3,
        step_tolerance: 1e-2,
        ..IkSettings::default()
    }
}

pub fn humanoid() -> TestRobot {
    let urdf = std::fs::read_to_string(repo().join("assets/humanoid/humanoid.urdf")).unwrap();
    TestRobot {
        model: RobotModel::from_urdf(&urdf, &humanoid_spec()).expect("the humanoid builds"),
        ik: humanoid_ik(),
    }
}

/// The 7-DOF arm with asymmetric limits (`tests/fixtures/arm7.toml`).
pub fn arm7_spec() -> ModelSpec {
    ModelSpec {
        controlled_joints: (1..=7).map(|i| format!("a{i}")).collect(),
        end_effector_link: "flange".into(),
        link_from_tool: pose_from_xyz_rpy([0.0, 0.0, 0.05], [0.0; 3]),
        weights: vec![1.0; 7],
        reference: HashMap::from([
            ("a2".to_string(), 0.5),
            ("a4".to_string(), 1.2),
            ("a6".to_string(), 0.6),
        ]),
    }
}

pub fn arm7() -> TestRobot {
    let urdf = std::fs::read_to_string(repo().join("tests/fixtures/arm7.urdf")).unwrap();
    TestRobot {
        model: RobotModel::from_urdf(&urdf, &arm7_spec()).expect("the 7-DOF fixture builds"),
        // The fixture's config has no `[ik]` section: the config reader's defaults.
        ik: IkSettings::default(),
    }
}

pub fn planar_urdf() -> String {
    std::fs::read_to_string(fixture("planar.urdf")).unwrap()
}

pub fn planar_spec() -> ModelSpec {
    ModelSpec {
        controlled_joints: vec!["shoulder".into(), "elbow".into(), "extend".into()],
        end_effector_link: "tip".into(),
        link_from_tool: Pose::identity(),
        weights: vec![1.0, 1.0, 1.0],
        reference: HashMap::new(),
    }
}

pub fn planar() -> RobotModel {
    RobotModel::from_urdf(&planar_urdf(), &planar_spec()).unwrap()
}

/// A random configuration within `fraction` of each joint's range around the reference.
pub fn random_config(model: &RobotModel, rng: &mut Rng, fraction: f64) -> Vec<f64> {
    model
        .joints()
        .iter()
        .zip(model.reference())
        .map(|(j, &r)| {
            let lo = r + fraction * (j.lower - r);
            let hi = r + fraction * (j.upper - r);
            rng.range(lo, hi)
        })
        .collect()
}

/// A figure eight around `centre` in the y-z plane with constant orientation.
pub fn figure_eight(centre: &Pose, width_m: f64, height_m: f64, period_s: f64, samples: usize) -> Vec<Pose> {
    (0..samples)
        .map(|j| {
            let phase = 2.0 * std::f64::consts::PI * j as f64 / 120.0 / period_s;
            let mut p = *centre;
            p.translation.vector.y += width_m * phase.sin();
            p.translation.vector.z += height_m * phase.sin() * phase.cos();
            p
        })
        .collect()
}
