//! `ilc-console learn`: a whole learning session, headless, on the simulator.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ilc_core::ilc::{FloorTarget, Gain, LawKind};
use serde_json::json;

use super::anyhow_lite::Result;
use super::twin::{SimSetup, TwinArgs};
use crate::config::LoadedRobot;
use crate::control::{TrialOutcome, TrialRecord};
pub use crate::learning::{CONTROL_RATE_HZ, load_task};
use crate::learning::{
    FilterSettings, LearnerSettings, SimulatedRun, TrialDone, TrialSummary, defaults, run_simulated,
};
use crate::recording::{RecordedRobot, RecordingHeader, RecordingTail, write_finished_trial};
use ilc_formats::csv::write_rows;

#[derive(Debug, Clone, clap::Args)]
pub struct LearnArgs {
    #[command(flatten)]
    pub twin: TwinArgs,
    /// One gain for all six axes, or six comma-separated (x,y,z,rx,ry,rz); each 0 < γ ≤ 1.
    /// Default: the law's own (0.3 for `paper`, 1 for `secant`).
    #[arg(long)]
    pub gamma: Option<Gain>,
    /// Learning law: `paper` or `secant`.
    #[arg(long, default_value = "paper")]
    pub law: LawKind,
    /// Trial budget (trial 1 included).
    #[arg(long, default_value_t = defaults::MAX_TRIALS)]
    pub max_trials: usize,
    /// Stop after this many trials without a new best e_norm.
    #[arg(long, default_value_t = defaults::PATIENCE)]
    pub patience: usize,
    /// Seed of the simulated robot's errors and noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop as soon as a trial reaches this repeatability floor (e_norm, as
    /// `floor` measures it) times `--floor-factor`.
    #[arg(long)]
    pub floor: Option<f64>,
    #[arg(long, default_value_t = FloorTarget::DEFAULT_FACTOR)]
    pub floor_factor: f64,
    /// Zero-phase filter cutoff (Hz); 0 turns filtering off.
    #[arg(long, default_value_t = 1.0)]
    pub cutoff_hz: f64,
    /// Operating limits tighter than the URDF's, `joint=lower:upper` (rad); repeatable.
    #[arg(long = "limit")]
    pub limits: Vec<String>,
    /// Probability per mocap frame that a marker occlusion starts.
    #[arg(long, default_value_t = 0.0)]
    pub mocap_dropout: f64,
    /// Output folder for summary.json, learned_command.csv and every
    /// trial's recording (`trials/trial-NNN.mcap`).
    #[arg(long)]
    pub out: PathBuf,
}

/// Trial recordings of a headless run, in `<out>/trials/`, written by the
/// console's own recorder. The first failure is kept and reported by
/// [`TrialFiles::finish`]; later trials are then not written.
pub struct TrialFiles {
    dir: PathBuf,
    metadata: BTreeMap<String, String>,
    settings: BTreeMap<String, String>,
    robot: RecordedRobot,
    joint_names: Vec<String>,
    reference: Arc<Vec<ilc_core::kinematics::Pose>>,
    period_s: f64,
    error: Option<crate::recording::RecordingError>,
}

impl TrialFiles {
    pub fn new(
        out: &Path,
        source: &str,
        robot: &LoadedRobot,
        model: &LoadedRobot,
        reference: &ilc_core::tasks::Trajectory,
    ) -> Result<TrialFiles> {
        let dir = out.join("trials");
        std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let mut metadata = BTreeMap::new();
        metadata.insert("source".to_string(), source.to_string());
        metadata.insert("config".to_string(), robot.source.path().display().to_string());
        metadata.insert("model".to_string(), model.source.path().display().to_string());
        Ok(TrialFiles {
            dir,
            metadata,
            settings: BTreeMap::new(),
            robot: RecordedRobot::of(robot),
            joint_names: model.model.joint_names().map(String::from).collect(),
            reference: Arc::new(reference.poses.clone()),
            period_s: reference.sample_period_s,
            error: None,
        })
    }

    /// Adds a setting to every recording's `trial` and `settings` metadata.
    pub fn note(&mut self, key: &str, value: &str) {
        self.metadata.insert(key.to_string(), value.to_string());
        self.settings.insert(key.to_string(), value.to_string());
    }

    pub fn write(
        &mut self,
        trial: usize,
        desired: &[ilc_core::kinematics::Pose],
        record: &TrialRecord,
        filtered: Option<Vec<ilc_core::nalgebra::Vector6<f64>>>,
        metrics: Option<ilc_core::ilc::TrialMetrics>,
    ) {
        if self.error.is_some() {
            return;
        }
        let mut metadata = self.metadata.clone();
        metadata.insert("trial".into(), trial.to_string());
        let header = RecordingHeader {
            session_id: crate::ids::SessionId(0),
            trial,
            joint_names: self.joint_names.clone(),
            reference: self.reference.clone(),
            desired: Arc::new(desired.to_vec()),
            metadata,
            settings: self.settings.clone(),
            robot: Some(self.robot.clone()),
        };
        let tail = RecordingTail::of_trial(
            record,
            &self.reference,
            self.period_s,
            filtered,
            metrics,
            outcome_name(&record.outcome),
        );
        let path = trial_path(&self.dir, trial);
        if let Err(e) = write_finished_trial(&path, header, record, self.period_s, tail) {
            self.error = Some(e);
        }
    }

    pub fn finish(self) -> Result<()> {
        match self.error {
            Some(e) => Err(format!("recording a trial failed: {e}").into()),
            None => Ok(()),
        }
    }
}

/// `trials/trial-007.mcap`: names sort in trial order.
pub fn trial_path(dir: &Path, trial: usize) -> PathBuf {
    dir.join(format!("trial-{trial:03}.mcap"))
}

pub fn outcome_name(outcome: &TrialOutcome) -> &'static str {
    match outcome {
        TrialOutcome::Completed => "completed",
        TrialOutcome::Aborted { .. } => "aborted",
        TrialOutcome::Failed { .. } => "failed",
    }
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    let template = format!("[{{bar:30}}] {what} {{pos}}/{{len}}  {{msg}}");
    if let Ok(style) = indicatif::ProgressStyle::with_template(&template) {
        bar.set_style(style.progress_chars("#>."));
    }
    bar
}

fn progress_line(bar: &indicatif::ProgressBar, summary: &TrialSummary) {
    bar.set_position(summary.trial as u64);
    bar.set_message(
        summary
            .metrics
            .map(|m| format!("e_norm {:.3e}", m.e_norm))
            .unwrap_or_else(|| "not evaluated".into()),
    );
}

/// `--floor` and `--floor-factor` as the stop rule's floor.
pub fn floor_target(floor: Option<f64>, factor: f64) -> Result<Option<FloorTarget>> {
    let Some(e_norm) = floor else { return Ok(None) };
    if !(e_norm.is_finite() && e_norm > 0.0) {
        return Err(format!("--floor must be a positive e_norm, got {e_norm}").into());
    }
    if !(factor.is_finite() && factor >= 1.0) {
        return Err(format!("--floor-factor must be at least 1, got {factor}").into());
    }
    Ok(Some(FloorTarget { e_norm, factor }))
}

pub fn run(args: &LearnArgs) -> Result<()> {
    let SimSetup {
        robot,
        model,
        mut sim,
        scenario,
        reference,
    } = args.twin.load(&args.limits)?;
    let law = args.law;
    let gain = match args.gamma {
        Some(g) => g,
        None => Gain::uniform(law.default_gain()).expect("defaults are valid"),
    };
    if !(args.mocap_dropout >= 0.0 && args.mocap_dropout < 1.0) {
        return Err(format!("--mocap-dropout must be in [0, 1), got {}", args.mocap_dropout).into());
    }
    if args.max_trials == 0 {
        return Err("--max-trials must be at least 1".into());
    }
    sim.mocap.dropout_probability = args.mocap_dropout;
    let settings = LearnerSettings {
        law,
        gain,
        filter: FilterSettings::with_cutoff(args.cutoff_hz),
        stop: defaults::stop_rule(
            args.patience,
            args.max_trials,
            floor_target(args.floor, args.floor_factor)?,
        ),
        max_gap_fraction: defaults::MAX_GAP_FRACTION,
    };
    let bar = progress_bar(args.max_trials as u64, "trial");
    let mut files = TrialFiles::new(&args.out, "ilc-console learn", &robot, &model, &reference)?;
    files.note("task", &args.twin.task);
    files.note("scenario", scenario.as_str());
    files.note("seed", &args.seed.to_string());
    files.note("law", law.as_str());
    files.note("gamma", &format!("{:?}", gain.values()));
    files.note("cutoff_hz", &args.cutoff_hz.to_string());
    let run = SimulatedRun {
        plant: &robot,
        sim: &sim,
        scenario,
        seed: args.seed,
        model: &model,
        reference,
        settings,
    };
    let mut convergence = Vec::new();
    let (session, report) = run_simulated(&run, &mut |done: TrialDone<'_>| {
        progress_line(&bar, done.summary);
        convergence.push(crate::session::ConvergenceView::of(done.convergence));
        files.write(
            done.planned.trial,
            &done.planned.desired,
            done.record,
            done.update.map(|u| u.filtered.clone()),
            done.summary.metrics,
        );
    })?;
    files.finish()?;
    bar.finish_and_clear();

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
        "task": args.twin.task,
        "scenario": scenario.as_str(),
        "law": law.as_str(),
        "gamma": gain.values(),
        "seed": args.seed,
        "model": model.source.path().display().to_string(),
        "trials": session.trials().iter().zip(&convergence).map(|(t, c)| json!({
            "trial": t.trial,
            "e_norm": t.metrics.map(|m| m.e_norm),
            "max_position_error_m": t.metrics.map(|m| m.max_position_error_m),
            "max_orientation_error_rad": t.metrics.map(|m| m.max_orientation_error_rad),
            "ik_seconds": t.ik_seconds,
            "ik_failures": t.ik_failures,
            "mocap_gap_fraction": t.mocap_gap_fraction,
            "learned_from": t.learned_from,
            // The check of the update this trial fed (the next command).
            "convergence": {
                "verdict": c.verdict,
                "worst_factor": c.worst_factor,
                "worst_hz": c.worst_hz,
                "worst_axis": c.worst_axis,
                "reason": c.reason,
            },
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
