//! `ilc-console learn`: a whole learning session, headless, on the simulator.

use std::io::Write as _;
use std::path::PathBuf;

use ilc_core::ilc::{Gain, LawKind, StopRule};
use serde_json::json;

use super::anyhow_lite::Result;
use crate::config::{ConfigSource, LoadedRobot, load_robot_from, load_simulation_from};
pub use crate::learning::load_task;
use crate::learning::{FilterSettings, Session, SessionSettings, TrialSummary, run_headless};
use crate::sim::{Scenario, simulate};
use crate::trial::{ExecOptions, FreeRunning};
use ilc_formats::csv::write_rows;

/// Control rate of the simulated link (Hz).
pub const CONTROL_RATE_HZ: f64 = 120.0;

#[derive(Debug, Clone, clap::Args)]
pub struct LearnArgs {
    /// Robot config (TOML); the built-in default humanoid without it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// `lemniscate`, `glass`, or a CSV of timed poses `t,x,y,z,qx,qy,qz,qw`.
    #[arg(long)]
    pub task: String,
    /// `identified` or `pot-miscalibration`.
    #[arg(long, default_value = "identified")]
    pub scenario: String,
    /// One gain for all six axes, or six comma-separated (x,y,z,rx,ry,rz); each 0 < γ ≤ 1.
    /// Default: the law's own (0.3 for `paper`, 1 for `secant`).
    #[arg(long)]
    pub gamma: Option<String>,
    /// Learning law: `paper` or `secant`.
    #[arg(long, default_value = "paper")]
    pub law: String,
    /// Trial budget (trial 1 included).
    #[arg(long, default_value_t = 30)]
    pub max_trials: usize,
    /// Stop after this many trials without a new best e_norm.
    #[arg(long, default_value_t = 3)]
    pub patience: usize,
    /// Seed of the simulated robot's errors and noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Zero-phase filter cutoff (Hz); 0 turns filtering off.
    #[arg(long, default_value_t = 1.0)]
    pub cutoff_hz: f64,
    /// Operating limits tighter than the URDF's, `joint=lower:upper` (rad); repeatable.
    #[arg(long = "limit")]
    pub limits: Vec<String>,
    /// Probability per mocap frame that a marker occlusion starts.
    #[arg(long, default_value_t = 0.0)]
    pub mocap_dropout: f64,
    /// Output folder for summary.json and learned_command.csv.
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_gamma(text: &str) -> Result<Gain> {
    let values = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| format!("--gamma: `{v}` is not a number"))
        })
        .collect::<std::result::Result<Vec<f64>, String>>()?;
    Ok(Gain::from_slice(&values).map_err(|e| format!("--gamma: {e}"))?)
}

fn apply_limits(robot: &mut LoadedRobot, limits: &[String]) -> Result<()> {
    for spec in limits {
        let bad = || format!("--limit `{spec}`: expected joint=lower:upper");
        let (name, range) = spec.split_once('=').ok_or_else(bad)?;
        let (lo, hi) = range.split_once(':').ok_or_else(bad)?;
        let lo: f64 = lo.trim().parse().map_err(|_| bad())?;
        let hi: f64 = hi.trim().parse().map_err(|_| bad())?;
        let k = robot
            .model
            .joint_index(name.trim())
            .ok_or_else(|| format!("--limit: unknown joint `{name}`"))?;
        robot.model.set_limits(k, lo, hi).map_err(|e| format!("--limit: {e}"))?;
    }
    Ok(())
}

fn progress_line(summary: &TrialSummary, budget: usize) {
    let width = 30;
    let done = (summary.trial * width / budget.max(1)).min(width);
    let e = summary
        .metrics
        .map(|m| format!("{:.3e}", m.e_norm))
        .unwrap_or_else(|| "-".into());
    eprint!(
        "\r[{}{}] trial {:>2}/{budget}  e_norm {e}   ",
        "#".repeat(done),
        ".".repeat(width - done),
        summary.trial
    );
    let _ = std::io::stderr().flush();
}

pub fn run(args: &LearnArgs) -> Result<()> {
    let source = ConfigSource::from_arg(args.config.as_deref());
    let mut robot = load_robot_from(&source)?;
    apply_limits(&mut robot, &args.limits)?;
    let mut sim = load_simulation_from(&source)?;
    let scenario = Scenario::parse(&args.scenario).ok_or_else(|| {
        format!(
            "--scenario must be `identified` or `pot-miscalibration`, not `{}`",
            args.scenario
        )
    })?;
    let law =
        LawKind::parse(&args.law).ok_or_else(|| format!("--law must be `paper` or `secant`, not `{}`", args.law))?;
    let gain = match &args.gamma {
        Some(g) => parse_gamma(g)?,
        None => Gain::uniform(law.default_gain()).expect("defaults are valid"),
    };
    if !(args.mocap_dropout >= 0.0 && args.mocap_dropout < 1.0) {
        return Err(format!("--mocap-dropout must be in [0, 1), got {}", args.mocap_dropout).into());
    }
    if args.max_trials == 0 {
        return Err("--max-trials must be at least 1".into());
    }
    let (reference, payload_kg) = load_task(&robot, &args.task, CONTROL_RATE_HZ)?;
    sim.payload_kg = payload_kg;
    sim.mocap.dropout_probability = args.mocap_dropout;
    let filter = if args.cutoff_hz == 0.0 {
        FilterSettings {
            enabled: false,
            ..FilterSettings::default()
        }
    } else {
        FilterSettings {
            cutoff_hz: args.cutoff_hz,
            ..FilterSettings::default()
        }
    };
    let settings = SessionSettings {
        law,
        gain,
        filter,
        stop: StopRule {
            patience: args.patience,
            max_trials: args.max_trials,
            min_relative_improvement: 0.0,
        },
        max_gap_fraction: 0.05,
    };
    let mut session = Session::new(robot.solver(), reference, settings)?;
    let (mut link, mut mocap) = simulate(&robot.model, &sim, scenario, args.seed, 1.0 / CONTROL_RATE_HZ);
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;

    let budget = args.max_trials;
    let report = run_headless(
        &mut session,
        &mut link,
        &mut mocap,
        &mut FreeRunning,
        &ExecOptions::default(),
        &mut |s| progress_line(s, budget),
    )?;
    eprintln!();

    println!(
        "{:>5}  {:>11}  {:>12}  {:>14}  {:>8}",
        "trial", "e_norm", "max_pos_m", "max_orient_rad", "ik_s"
    );
    for t in session.trials() {
        match t.metrics {
            Some(m) => println!(
                "{:>5}  {:>11.3e}  {:>12.3e}  {:>14.3e}  {:>8.4}",
                t.trial, m.e_norm, m.max_position_error_m, m.max_orientation_error_rad, t.ik_seconds
            ),
            None => println!("{:>5}  {:>11}  (not evaluated: {:?})", t.trial, "-", t.outcome),
        }
    }
    let (best_trial, best_e) = session.best().ok_or("no trial could be evaluated")?;
    let first = session
        .trials()
        .first()
        .and_then(|t| t.metrics)
        .map(|m| m.e_norm)
        .unwrap_or(f64::NAN);
    println!(
        "best: trial {best_trial}, e_norm {best_e:.3e} ({:.0}× below trial 1); stopped: {}",
        first / best_e,
        report.stopped_because
    );

    let summary = json!({
        "task": args.task,
        "scenario": scenario.as_str(),
        "law": law.as_str(),
        "gamma": gain.values(),
        "seed": args.seed,
        "trials": session.trials().iter().map(|t| json!({
            "trial": t.trial,
            "e_norm": t.metrics.map(|m| m.e_norm),
            "max_position_error_m": t.metrics.map(|m| m.max_position_error_m),
            "max_orientation_error_rad": t.metrics.map(|m| m.max_orientation_error_rad),
            "ik_seconds": t.ik_seconds,
            "ik_failures": t.ik_failures,
            "mocap_gap_fraction": t.mocap_gap_fraction,
            "learned_from": t.learned_from,
        })).collect::<Vec<_>>(),
        "best_trial": best_trial,
        "stopped_because": report.stopped_because,
    });
    let summary_path = args.out.join("summary.json");
    std::fs::write(&summary_path, serde_json::to_string_pretty(&summary)?)?;

    let command = session.learned_command().ok_or("no learned command")?;
    let names: Vec<&str> = robot.model.joint_names().collect();
    let period = session.reference().sample_period_s;
    let rows = command.iter().enumerate().map(|(j, q)| {
        std::iter::once(format!("{:.6}", j as f64 * period))
            .chain(q.iter().map(|v| v.to_string()))
            .collect()
    });
    let csv_path = args.out.join("learned_command.csv");
    std::fs::write(
        &csv_path,
        write_rows(std::iter::once("t").chain(names.iter().copied()), rows),
    )?;
    println!("wrote: {} and {}", summary_path.display(), csv_path.display());
    Ok(())
}
