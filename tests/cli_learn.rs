//! `ilc-console learn` end to end: outputs on disk and refusals.

use crate::common;

use common::*;

fn learn(args: &[&str]) -> std::process::Output {
    console_cli().arg("learn").args(args).output().unwrap()
}

#[test]
fn learn_writes_summary_and_learned_command() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let run = learn(&[
        "--task",
        "glass",
        "--max-trials",
        "4",
        "--seed",
        "3",
        "--gamma",
        "0.3,0.3,0.3,0.3,0.3,0.3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout}{}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains("e_norm") && stdout.contains("best: trial"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["task"], "glass");
    assert_eq!(summary["scenario"], "identified");
    assert_eq!(summary["law"], "paper");
    assert_eq!(summary["seed"], 3);
    assert_eq!(summary["gamma"].as_array().unwrap().len(), 6);
    let trials = summary["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 4);
    assert_eq!(trials[0]["trial"], 1);
    let e: Vec<f64> = trials.iter().map(|t| t["e_norm"].as_f64().unwrap()).collect();
    assert!(e[3] < e[0] / 5.0, "{e:?}");
    assert!(
        trials
            .iter()
            .all(|t| t["ik_seconds"].as_f64().unwrap() > 0.0 && t["max_position_error_m"].as_f64().unwrap() > 0.0)
    );
    assert_eq!(summary["best_trial"], 4);
    assert_eq!(summary["stopped_because"], "max_trials");
    let csv = std::fs::read_to_string(out.join("learned_command.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines.next().unwrap().starts_with("t,j01_hip_pitch,"));
    assert_eq!(lines.count(), 721, "6 s at 120 Hz, both ends included");
}

#[test]
fn learn_refuses_bad_input_with_clear_messages() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let o = out.to_str().unwrap();
    let empty = write_temp(dir.path(), "empty.csv", "");
    let backwards = write_temp(
        dir.path(),
        "back.csv",
        "t,x,y,z,qx,qy,qz,qw\n0,0.5,-0.2,1.2,0,0,0,1\n1,0.5,-0.2,1.2,0,0,0,1\n0.5,0.5,-0.2,1.2,0,0,0,1\n",
    );
    let far = write_temp(
        dir.path(),
        "far.csv",
        "t,x,y,z,qx,qy,qz,qw\n0,0.45,-0.22,1.3,0.7071068,0,0.7071068,0\n3,2.5,-0.22,1.3,0.7071068,0,0.7071068,0\n",
    );
    // A day-long task would take gigabytes to resample: refused by its bound.
    let long = write_temp(
        dir.path(),
        "long.csv",
        "t,x,y,z,qx,qy,qz,qw\n0,0.45,-0.22,1.3,0.7071068,0,0.7071068,0\n1e8,0.45,-0.22,1.3,0.7071068,0,0.7071068,0\n",
    );
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--task", long.to_str().unwrap()], "at most 600 s is accepted"),
        (vec!["--task", "glass", "--gamma", "1.5"], "γ1 = 1.5 is out of range"),
        (vec!["--task", "glass", "--gamma", "0"], "out of range"),
        (vec!["--task", "glass", "--gamma", "0.3,0.3"], "give one gain or six"),
        (vec!["--task", "glass", "--gamma", "abc"], "`abc` is not a number"),
        (
            vec!["--task", "glass", "--law", "magic"],
            "invalid value 'magic' for '--law <LAW>': no learning law is called `magic`",
        ),
        (
            vec!["--task", "glass", "--scenario", "broken"],
            "invalid value 'broken' for '--scenario <SCENARIO>'",
        ),
        (vec!["--task", empty.to_str().unwrap()], "the file is empty"),
        (
            vec!["--task", backwards.to_str().unwrap()],
            "time must increase strictly: row 3",
        ),
        (vec!["--task", far.to_str().unwrap()], "the path is unreachable"),
        (
            vec!["--task", "glass", "--limit", "j21_r_shoulder_abd=1:0"],
            "min 1 > max 0",
        ),
        (vec!["--task", "glass", "--limit", "nope=0:1"], "unknown joint `nope`"),
    ];
    for (args, message) in cases {
        let mut full = args.clone();
        full.extend(["--out", o]);
        let run = learn(&full);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{args:?} should fail");
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
    assert!(
        !out.join("summary.json").exists(),
        "nothing is written for refused input"
    );
}
