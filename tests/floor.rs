//! The repeatability floor: measured from repeats of one command, it is
//! where learning ends up, and the stop rule can stop there.

use crate::common;

use std::path::Path;

use common::*;
use serde_json::Value;

fn cli(args: &[&str]) -> Value {
    console_cli_ok(args);
    let dir = Path::new(args[args.iter().position(|a| *a == "--out").unwrap() + 1]);
    let file = if args[0] == "floor" {
        "floor.json"
    } else {
        "summary.json"
    };
    serde_json::from_str(&std::fs::read_to_string(dir.join(file)).unwrap()).unwrap()
}

#[test]
fn the_floor_from_repeats_is_where_learning_ends_and_the_stop_rule_can_stop_there() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (f, l, s) = (out("floor"), out("learn"), out("stopped"));
    let floor = cli(&["floor", "--task", "lemniscate", "--repeats", "8", "--out", &f]);
    let floor_e = floor["floor_e_norm"].as_f64().unwrap();
    assert_eq!(floor["per_repeat_e_norm"].as_array().unwrap().len(), 8);
    assert_eq!(std::fs::read_dir(dir.path().join("floor/trials")).unwrap().count(), 8);
    // The repeatable error is what learning removes: orders of magnitude more.
    assert!(floor["repeatable_e_norm"].as_f64().unwrap() > 100.0 * floor_e);

    // Learning with patience to spare: the converged trials (16–25) hover
    // around the floor.
    let learned = cli(&[
        "learn",
        "--task",
        "lemniscate",
        "--max-trials",
        "25",
        "--patience",
        "100",
        "--out",
        &l,
    ]);
    let e: Vec<f64> = learned["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["e_norm"].as_f64().unwrap())
        .collect();
    let converged = e[15..].iter().sum::<f64>() / e[15..].len() as f64;
    let ratio = floor_e / converged;
    eprintln!("floor {floor_e:.3e}, converged learning {converged:.3e} (ratio {ratio:.2})");
    assert!(
        (0.5..=2.0).contains(&ratio),
        "floor {floor_e:.3e} vs learning {converged:.3e}"
    );

    // Stopping at the floor spends fewer trials than waiting out a patience of 100.
    let floor_arg = floor_e.to_string();
    let stopped = cli(&[
        "learn",
        "--task",
        "lemniscate",
        "--max-trials",
        "25",
        "--patience",
        "100",
        "--floor",
        &floor_arg,
        "--out",
        &s,
    ]);
    assert_eq!(stopped["stopped_because"], "at_floor");
    let trials = stopped["trials"].as_array().unwrap();
    assert!(trials.len() < 25);
    let last = trials.last().unwrap()["e_norm"].as_f64().unwrap();
    assert!(last <= 1.5 * floor_e);
    // Until the stop, the session is the one that ran on: same seed, same trials.
    for (a, b) in trials.iter().zip(learned["trials"].as_array().unwrap()) {
        assert_eq!(a["e_norm"], b["e_norm"]);
    }
}
