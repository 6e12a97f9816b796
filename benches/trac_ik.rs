//! Cold IK on TRAC-IK's published protocol (Beeson & Ames, 2015): 10,000
//! random configurations inside the joint limits per robot, their forward
//! kinematics as targets, each solved from the mid-range pose to the full
//! 6-D pose at 1e-5 within 5 ms; success %, mean and p99 time, for
//! `cold = "feasible"` and `"optimal"`. A solve that ends after 5 ms counts
//! as a failure, as in TRAC-IK's figures.
//!
//! Robots: the default humanoid, the 7-DOF arm fixture, and any robot
//! configs in `ILC_BENCH_ROBOTS` (`:`-separated paths);
//! `benches/trac_ik/robots.sh` installs example-robot-data's Panda, Talos
//! and Unitree G1 in a venv and prints that variable.
//!
//! `cargo bench --bench trac_ik` (`ILC_BENCH_SAMPLES` to change 10,000).

use std::path::{Path, PathBuf};
use std::time::Instant;

use ilc_console::config::{LoadedRobot, load_robot};
use ilc_core::ik::{ColdSolve, Ik, IkSettings};
use ilc_core::random::Rng;

const TIMEOUT_S: f64 = 0.005;

struct Row {
    solved: usize,
    mean_ms: f64,
    p99_ms: f64,
}

fn run(robot: &LoadedRobot, mode: ColdSolve, samples: usize) -> Row {
    let mut settings: IkSettings = robot.ik.clone();
    settings.tolerance = 1e-5;
    settings.restart.cold = mode;
    settings.restart.time_budget_s = Some(TIMEOUT_S);
    let mut ik = Ik::new(robot.model.clone(), settings).unwrap();
    let joints = robot.model.joints();
    let mid: Vec<f64> = joints
        .iter()
        .map(|j| {
            if j.lower.is_finite() && j.upper.is_finite() {
                0.5 * (j.lower + j.upper)
            } else {
                0.0
            }
        })
        .collect();
    let mut rng = Rng::new(2015);
    let mut times = Vec::with_capacity(samples);
    let mut solved = 0;
    for _ in 0..samples {
        let q: Vec<f64> = joints
            .iter()
            .map(|j| {
                let (lo, hi) = if j.lower.is_finite() && j.upper.is_finite() {
                    (j.lower, j.upper)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                rng.range(lo, hi)
            })
            .collect();
        let target = robot.model.forward(&q);
        let started = Instant::now();
        let s = ik.solve(&target, &mid).unwrap();
        let t = started.elapsed().as_secs_f64();
        times.push(t * 1e3);
        solved += usize::from(s.status.is_solved() && t <= TIMEOUT_S);
    }
    times.sort_by(f64::total_cmp);
    Row {
        solved,
        mean_ms: times.iter().sum::<f64>() / times.len() as f64,
        p99_ms: times[times.len() * 99 / 100],
    }
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is taken.
    let samples: usize = std::env::var("ILC_BENCH_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut robots: Vec<PathBuf> = vec![root.join("config/humanoid.toml"), root.join("tests/fixtures/arm7.toml")];
    if let Ok(extra) = std::env::var("ILC_BENCH_ROBOTS") {
        robots.extend(extra.split(':').filter(|s| !s.is_empty()).map(PathBuf::from));
    }
    println!("| robot | DOF | mode | solved | mean | p99 |");
    println!("|---|---|---|---|---|---|");
    for path in robots {
        let robot = load_robot(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        for (mode, label) in [(ColdSolve::Feasible, "feasible"), (ColdSolve::Optimal, "optimal")] {
            let r = run(&robot, mode, samples);
            println!(
                "| {name} | {} | {label} | {:.2} % | {:.3} ms | {:.3} ms |",
                robot.model.dof(),
                100.0 * r.solved as f64 / samples as f64,
                r.mean_ms,
                r.p99_ms
            );
        }
    }
}
