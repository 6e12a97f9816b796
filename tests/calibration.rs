//! Calibration from recorded trials, end to end through the CLI: `learn
//! --out` records trials, `calibrate` identifies the model from them, and
//! `learn --model` starts a new task with it.

use crate::common;

use std::path::{Path, PathBuf};

use common::*;
use ilc_console::config::{load_robot, load_simulation};
use ilc_console::sim::{Scenario, hidden_joint_errors};
use serde_json::Value;

/// Runs `learn` and returns its summary.
fn learn(config: &Path, model: Option<&Path>, task: &str, trials: usize, out: &Path) -> Value {
    let trials = trials.to_string();
    let mut args = vec![
        "learn",
        "--config",
        config.to_str().unwrap(),
        "--task",
        task,
        "--max-trials",
        &trials,
        "--patience",
        "100",
        "--out",
        out.to_str().unwrap(),
    ];
    if let Some(m) = model {
        args.extend(["--model", m.to_str().unwrap()]);
    }
    console_cli_ok(&args);
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn first_e_norm(summary: &Value) -> f64 {
    summary["trials"][0]["e_norm"].as_f64().unwrap()
}

/// A task neither calibration task contains: a circle in the x–z plane,
/// 7 cm across, 8 cm behind the glass path's plane.
fn circle_task(dir: &Path) -> PathBuf {
    let mut csv = String::from("t,x,y,z,qx,qy,qz,qw\n");
    for i in 0..=40 {
        let t = i as f64 * 0.2;
        let s = t / 8.0;
        let a = 2.0 * std::f64::consts::PI * (10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5));
        csv.push_str(&format!(
            "{t:.2},{:.6},-0.30,{:.6},0.7071068,0.0,0.7071068,0.0\n",
            0.52 + 0.07 * a.cos(),
            1.20 + 0.07 * a.sin()
        ));
    }
    write_temp(dir, "circle.csv", &csv)
}

/// Records four trials each of the writing and glass tasks, and calibrates.
fn record_and_calibrate(config: &Path, dir: &Path, extra: &[&str]) -> (PathBuf, Value) {
    let writing = dir.join("writing");
    let glass = dir.join("glass");
    learn(config, None, "lemniscate", 4, &writing);
    learn(config, None, "glass", 4, &glass);
    assert_eq!(std::fs::read_dir(writing.join("trials")).unwrap().count(), 4);
    let out = dir.join("calibrated");
    let mut args = vec![
        "calibrate",
        "--config",
        config.to_str().unwrap(),
        "--recordings",
        writing.to_str().unwrap(),
        glass.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    console_cli_ok(&args);
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap()).unwrap();
    (out, report)
}

#[test]
fn a_model_calibrated_on_writing_and_glass_trials_starts_an_unseen_task_far_closer() {
    let dir = tempfile::tempdir().unwrap();
    let config = repo().join("config/humanoid.toml");
    let (out, report) = record_and_calibrate(&config, dir.path(), &[]);
    for f in ["robot.toml", "calibrated.urdf", "calibration.json", "calibration.html"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let html = std::fs::read_to_string(out.join("calibration.html")).unwrap();
    assert!(html.contains("id=\"parameters\"") && html.contains("Posture advice"));
    assert!(
        html.contains("<figure><img") && !html.contains("Plots not drawn"),
        "the report's figures are drawn"
    );
    // Every 4th recording is held out: one writing and one glass trial.
    let held: Vec<&Value> = report["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["held_out"] == true)
        .collect();
    assert_eq!(held.len(), 2);
    let before = report["held_out_residual"]["before"]["rms_position_m"]
        .as_f64()
        .unwrap();
    let after = report["held_out_residual"]["after"]["rms_position_m"].as_f64().unwrap();
    assert!(after < before / 5.0, "held-out residual {before} m -> {after} m");
    assert!(report["identifiability"]["condition_number"].as_f64().unwrap() >= 1.0);
    assert!(report["identifiability"]["identified"].as_u64().unwrap() > 10);

    let circle = circle_task(dir.path());
    let task = circle.to_str().unwrap();
    let nominal = learn(&config, None, task, 1, &dir.path().join("nominal"));
    let calibrated = learn(
        &config,
        Some(&out.join("robot.toml")),
        task,
        1,
        &dir.path().join("with-model"),
    );
    let (e0, e1) = (first_e_norm(&nominal), first_e_norm(&calibrated));
    eprintln!(
        "unseen task, trial 1: e_norm {e0:.3e} nominal, {e1:.3e} calibrated ({:.0}×)",
        e0 / e1
    );
    assert!(e1 * 5.0 < e0, "trial 1 e_norm {e0:.3e} nominal vs {e1:.3e} calibrated");
    assert_eq!(calibrated["seed"], nominal["seed"]);
}

#[test]
fn identified_joint_offsets_match_the_simulators_hidden_ones() {
    // Only joint zeros and sensor biases are wrong: every other parameter's
    // truth is zero, so what is regrouped into an offset adds nothing and
    // the identified offsets must be the hidden ones.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo().join("config/humanoid.toml"))
        .unwrap()
        .replace(
            "../assets/humanoid/humanoid.urdf",
            repo().join("assets/humanoid/humanoid.urdf").to_str().unwrap(),
        )
        .replace("link_length_error_m = 0.003", "link_length_error_m = 0.0")
        .replace("axis_misalignment_rad = 0.008", "axis_misalignment_rad = 0.0")
        .replace("pot_gain_error = 0.005", "pot_gain_error = 0.0")
        .replace("body_compliance_rad_per_nm = 2e-4", "body_compliance_rad_per_nm = 0.0")
        .replace("arm_compliance_rad_per_nm = 1.5e-3", "arm_compliance_rad_per_nm = 0.0");
    let config = write_temp(dir.path(), "offsets-only.toml", &text);
    // The embedded simulator's mocap is registered exactly, as after `register`.
    let (_, report) = record_and_calibrate(&config, dir.path(), &["--keep-registration"]);

    let robot = load_robot(&config).unwrap();
    let sim = load_simulation(&config).unwrap();
    let truth = hidden_joint_errors(&robot.model, &sim, Scenario::Identified, 1);
    let mut checked = Vec::new();
    for (k, name) in robot.model.joint_names().enumerate() {
        let p = report["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == format!("{name}.offset"))
            .unwrap();
        if p["identified"] != true {
            continue;
        }
        // The true angle is reading − bias + offset (sensor gains are exact here).
        let hidden = truth.offsets[k] - truth.biases[k];
        let (value, se) = (p["value"].as_f64().unwrap(), p["standard_error"].as_f64().unwrap());
        eprintln!("{name}: identified {value:+.5} ± {se:.5}, hidden {hidden:+.5}");
        checked.push((name.to_string(), value, se, hidden));
    }
    assert!(checked.len() >= 12, "only {} offsets identified", checked.len());
    for (name, value, se, hidden) in checked {
        // Body joints barely move in these tasks: their offsets are known
        // less well, but still better than the 0.02 rad they are drawn with.
        assert!(se > 0.0 && se < 0.015, "{name}: standard error {se}");
        assert!(
            (value - hidden).abs() <= 3.0 * se,
            "{name}: {value} ± {se} vs hidden {hidden}"
        );
    }
}
