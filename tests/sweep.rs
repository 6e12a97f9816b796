//! `ilc-console sweep`: a grid of learning sessions in parallel, the same
//! results whatever the number of threads, one recommendation.

use crate::common;

use common::*;
use serde_json::Value;

fn sweep(out: &std::path::Path, jobs: &str) -> Value {
    let run = console_cli()
        .args([
            "sweep",
            "--task",
            "glass",
            "--law",
            "paper,secant",
            "--gamma",
            "0.3,1",
            "--cutoff",
            "1",
            "--seeds",
            "2",
            "--max-trials",
            "6",
            "--jobs",
            jobs,
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout}{}", String::from_utf8_lossy(&run.stderr));
    assert!(
        stdout.contains("recommended:") && stdout.contains("sessions/s"),
        "{stdout}"
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap()
}

#[test]
fn a_sweep_is_deterministic_per_seed_whatever_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let one = sweep(&dir.path().join("one"), "1");
    let two = sweep(&dir.path().join("two"), "2");
    assert_eq!(one["settings"], two["settings"]);
    assert_eq!(one["recommended"], two["recommended"]);
    let settings = one["settings"].as_array().unwrap();
    assert_eq!(settings.len(), 4);
    for s in settings {
        let seeds = s["seeds"].as_array().unwrap();
        assert_eq!(seeds.len(), 2);
        // Different seeds are different robots.
        assert_ne!(seeds[0]["final_e_norm"], seeds[1]["final_e_norm"]);
        assert!(s["median_final_e_norm"].as_f64().unwrap() < 3e-2);
    }
    assert!(one["recommended"]["law"].is_string());
    assert!(dir.path().join("one/sweep.csv").is_file());
    let csv = std::fs::read_to_string(dir.path().join("one/sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
}
