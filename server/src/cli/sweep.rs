//! `ilc-console sweep`: offline tuning on the simulated twin. Learning
//! sessions over laws × γ × cutoffs × seeds, in parallel across the cores,
//! reported per setting as a table (CSV, JSON) and a plot.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use ilc_core::ilc::{FloorTarget, Gain, LawKind};
use ilc_plot::{Figure, LineStyle, Panel, Series, palette};
use serde_json::json;

use super::anyhow_lite::Result;
use super::twin::{SimSetup, TwinArgs};
use crate::learning::defaults;
use crate::sweep::{MAX_SWEEP_SESSIONS, SettingSummary, SweepPlan, SweepSetting, recommend, run_sweep};

#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    #[command(flatten)]
    pub twin: TwinArgs,
    /// Laws, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "paper,secant", required = true)]
    pub law: Vec<LawKind>,
    /// γ values (one for all axes), comma-separated, each in (0, 1].
    #[arg(long, value_delimiter = ',', default_value = "0.3,0.6,1", value_parser = gamma, required = true)]
    pub gamma: Vec<f64>,
    /// Filter cutoffs (Hz), comma-separated; 0 = no filter.
    #[arg(long, value_delimiter = ',', default_value = "1", value_parser = cutoff, required = true)]
    pub cutoff: Vec<f64>,
    /// Seeds 1..=N of the simulated robot per setting.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Trial budget per session.
    #[arg(long, default_value_t = defaults::SWEEP_MAX_TRIALS)]
    pub max_trials: usize,
    #[arg(long, default_value_t = defaults::PATIENCE)]
    pub patience: usize,
    /// The measured repeatability floor (e_norm, as `floor` reports it):
    /// sessions stop there, and the target defaults to 1.5 × it.
    #[arg(long)]
    pub floor: Option<f64>,
    /// e_norm that counts as reached for trials-to-target (default: 1.5 × floor, else 1e-4).
    #[arg(long)]
    pub target: Option<f64>,
    /// Worker threads (default: the cores available).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder: sweep.json, sweep.csv, sweep.png.
    #[arg(long)]
    pub out: PathBuf,
}

/// One γ for all six axes, in (0, 1].
fn gamma(text: &str) -> std::result::Result<f64, String> {
    let g: f64 = text.trim().parse().map_err(|_| format!("`{text}` is not a number"))?;
    Gain::uniform(g).map(|_| g).map_err(|e| e.to_string())
}

/// A filter cutoff (Hz), finite and ≥ 0 (0: no filter).
fn cutoff(text: &str) -> std::result::Result<f64, String> {
    let c: f64 = text.trim().parse().map_err(|_| format!("`{text}` is not a number"))?;
    if c.is_finite() && c >= 0.0 {
        Ok(c)
    } else {
        Err(format!("{c} is not a cutoff ≥ 0 Hz"))
    }
}

fn setting_label(s: &SweepSetting) -> String {
    format!("{} γ={} fc={}", s.law.as_str(), s.gamma, s.cutoff_hz)
}

fn plot(summaries: &[SettingSummary], target: f64) -> Figure {
    let mut fig = Figure::new(1100, 620, 96.0);
    fig.title = "Sweep: final e_norm per setting (median and worst over seeds)".into();
    let x = |i: usize| i as f64 + 1.0;
    let median: Vec<[f64; 2]> = summaries
        .iter()
        .enumerate()
        .map(|(i, s)| [x(i), s.median_final_e_norm])
        .collect();
    let worst: Vec<[f64; 2]> = summaries
        .iter()
        .enumerate()
        .map(|(i, s)| [x(i), s.worst_final_e_norm])
        .collect();
    fig.panels.push(Panel {
        x_label: "setting (see sweep.csv)".into(),
        y_label: "final e_norm".into(),
        y_log: true,
        x_range: Some((0.5, summaries.len() as f64 + 0.5)),
        series: vec![
            Series::line("median", median, palette::BLUE, LineStyle::Solid)
                .with_width(0.0)
                .with_markers(9.0),
            Series::line("worst", worst, palette::RED, LineStyle::Solid)
                .with_width(0.0)
                .with_markers(6.0),
            Series::line(
                "target",
                vec![[0.5, target], [summaries.len() as f64 + 0.5, target]],
                palette::GREY,
                LineStyle::Dashed,
            ),
        ],
        legend: true,
        ..Default::default()
    });
    fig
}

pub fn run(args: &SweepArgs) -> Result<()> {
    let (laws, gammas, cutoffs) = (&args.law, &args.gamma, &args.cutoff);
    if args.seeds == 0 || args.max_trials == 0 || args.patience == 0 {
        return Err("--seeds, --max-trials and --patience must be at least 1".into());
    }
    let mut settings = Vec::new();
    for &law in laws {
        for &gamma in gammas {
            for &cutoff_hz in cutoffs {
                settings.push(SweepSetting { law, gamma, cutoff_hz });
            }
        }
    }
    let sessions = settings.len() as u64 * args.seeds;
    if sessions > MAX_SWEEP_SESSIONS as u64 {
        return Err(format!("{sessions} sessions requested; a sweep runs at most {MAX_SWEEP_SESSIONS}").into());
    }
    let floor = super::learn::floor_target(args.floor, FloorTarget::DEFAULT_FACTOR)?;
    let target = match (args.target, floor) {
        (Some(t), _) if t.is_finite() && t > 0.0 => t,
        (Some(t), _) => return Err(format!("--target must be a positive e_norm, got {t}").into()),
        (None, Some(f)) => f.threshold(),
        (None, None) => defaults::TARGET_E_NORM,
    };
    let SimSetup {
        robot,
        model,
        sim,
        scenario,
        reference,
    } = args.twin.load(&[])?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, 256);
    let plan = SweepPlan {
        plant: &robot,
        sim: &sim,
        scenario,
        model: &model,
        reference: &reference,
        settings,
        seeds: (1..=args.seeds).collect(),
        stop: defaults::stop_rule(args.patience, args.max_trials, floor),
        target_e_norm: target,
        jobs,
    };
    let started = Instant::now();
    let bar = super::learn::progress_bar(sessions, "sessions");
    let progress = |done: usize, _total: usize| bar.set_position(done as u64);
    let summaries = run_sweep(&plan, &progress, &AtomicBool::new(false)).ok_or("the sweep was cancelled")?;
    let seconds = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;

    let mut csv = String::from(
        "setting,law,gamma,cutoff_hz,median_trials_to_target,worst_trials_to_target,median_final_e_norm,worst_final_e_norm\n",
    );
    println!(
        "{:>3}  {:<24} {:>10} {:>9} {:>13} {:>13}",
        "#", "setting", "median ttt", "worst ttt", "median final", "worst final"
    );
    for (i, s) in summaries.iter().enumerate() {
        let worst = s.worst_trials_to_target.map_or("never".to_string(), |t| t.to_string());
        println!(
            "{:>3}  {:<24} {:>10.1} {:>9} {:>13.3e} {:>13.3e}",
            i + 1,
            setting_label(&s.setting),
            s.median_trials_to_target,
            worst,
            s.median_final_e_norm,
            s.worst_final_e_norm
        );
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{:e},{:e}",
            i + 1,
            s.setting.law.as_str(),
            s.setting.gamma,
            s.setting.cutoff_hz,
            s.median_trials_to_target,
            worst,
            s.median_final_e_norm,
            s.worst_final_e_norm
        );
    }
    let best = recommend(&summaries);
    if let Some(b) = best {
        println!("recommended: {}", setting_label(&b.setting));
    }
    println!(
        "{sessions} sessions in {seconds:.1} s on {jobs} threads ({:.2} sessions/s)",
        sessions as f64 / seconds
    );
    let setting_json = |s: &SweepSetting| json!({"law": s.law.as_str(), "gamma": s.gamma, "cutoff_hz": s.cutoff_hz});
    let json = json!({
        "task": args.twin.task,
        "config": robot.source.path().display().to_string(),
        "model": model.source.path().display().to_string(),
        "scenario": scenario.as_str(),
        "target_e_norm": target,
        "floor_e_norm": args.floor,
        "max_trials": args.max_trials,
        "patience": args.patience,
        "settings": summaries.iter().map(|s| json!({
            "setting": setting_json(&s.setting),
            "median_trials_to_target": s.median_trials_to_target,
            "worst_trials_to_target": s.worst_trials_to_target,
            "median_final_e_norm": s.median_final_e_norm,
            "worst_final_e_norm": s.worst_final_e_norm,
            "seeds": s.seeds.iter().map(|r| json!({
                "seed": r.seed, "trials_to_target": r.trials_to_target, "final_e_norm": r.final_e_norm,
                "best_e_norm": r.best_e_norm, "trials": r.trials, "stopped_because": r.stopped_because,
            })).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "recommended": best.map(|b| setting_json(&b.setting)),
        "run": {"sessions": sessions, "seconds": seconds, "jobs": jobs},
    });
    let json_path = args.out.join("sweep.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&json)?)?;
    std::fs::write(args.out.join("sweep.csv"), csv)?;
    match ilc_plot::Renderer::new().and_then(|r| r.render(&plot(&summaries, target))) {
        Ok(img) => std::fs::write(args.out.join("sweep.png"), img.to_png(96.0))?,
        Err(e) => eprintln!("sweep.png not drawn: {e}"),
    }
    println!("wrote: {} (and sweep.csv, sweep.png)", json_path.display());
    Ok(())
}
