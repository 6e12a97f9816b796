//! `ilc-console floor`: the repeatability floor on the simulated robot: the
//! trial-1 command repeated unchanged, its non-repeatable error measured.

use std::path::PathBuf;

use serde_json::json;

use super::anyhow_lite::Result;
use super::learn::TrialFiles;
use super::twin::{SimSetup, TwinArgs};
use crate::clock::FreeRunning;
use crate::control::ExecOptions;
use crate::learning::{CONTROL_RATE_HZ, MAX_FLOOR_REPEATS, floor_command, measure_floor};
use crate::sim::simulate;

#[derive(Debug, Clone, clap::Args)]
pub struct FloorArgs {
    #[command(flatten)]
    pub twin: TwinArgs,
    /// Seed of the simulated robot's errors and noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Repeats of the command (2 to 50).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Output folder: floor.json and every repeat's recording.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: &FloorArgs) -> Result<()> {
    if !(2..=MAX_FLOOR_REPEATS).contains(&args.repeats) {
        return Err(format!("--repeats must be 2..={MAX_FLOOR_REPEATS}, got {}", args.repeats).into());
    }
    let SimSetup {
        robot,
        model,
        sim,
        scenario,
        reference,
    } = args.twin.load(&[])?;
    let command = floor_command(model.solver(), &reference)?;
    let (mut link, mut mocap) = simulate(&robot.model, &sim, scenario, args.seed, 1.0 / CONTROL_RATE_HZ);
    let mut files = TrialFiles::new(&args.out, "ilc-console floor", &robot, &model, &reference)?;
    files.note("task", &args.twin.task);
    files.note("scenario", scenario.as_str());
    files.note("seed", &args.seed.to_string());
    let bar = super::learn::progress_bar(args.repeats as u64, "repeat");
    let floor = measure_floor(
        &command,
        &reference,
        args.repeats,
        &mut link,
        &mut mocap,
        &mut FreeRunning,
        &ExecOptions::default(),
        &mut |repeat, record| {
            bar.set_position(repeat as u64);
            files.write(repeat, &command.desired, record, None, None);
        },
    )?;
    bar.finish_and_clear();
    files.finish()?;
    println!(
        "floor: e_norm {:.3e} (non-repeatable) over {} samples; repeatable error e_norm {:.3e}",
        floor.e_norm, floor.samples, floor.repeatable_e_norm
    );
    let path = args.out.join("floor.json");
    let json = json!({
        "task": args.twin.task,
        "scenario": scenario.as_str(),
        "seed": args.seed,
        "repeats": args.repeats,
        "floor_e_norm": floor.e_norm,
        "repeatable_e_norm": floor.repeatable_e_norm,
        "per_repeat_e_norm": floor.per_repeat,
        "samples": floor.samples,
    });
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)?;
    println!("wrote: {}", path.display());
    Ok(())
}
