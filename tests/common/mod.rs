//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use ilc_console::config::{LoadedRobot, load_robot};
use ilc_core::kinematics::{ModelSpec, Pose, RobotModel};
use ilc_core::random::Rng;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn humanoid() -> LoadedRobot {
    load_robot(&repo().join("config/humanoid.toml")).expect("default robot loads")
}

pub fn planar_urdf() -> String {
    std::fs::read_to_string(repo().join("tests/fixtures/planar.urdf")).unwrap()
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

pub fn write_temp(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
