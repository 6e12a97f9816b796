//! `ilc-console calibrate`: kinematic calibration from recorded trials.

use std::path::PathBuf;

use super::anyhow_lite::Result;
use crate::calibration::{CalibrationJob, MAX_SAMPLES_PER_RECORDING, load_samples, run_calibration, write_outputs};
use crate::config::{ConfigSource, load_robot_from};
use crate::recording::find_recordings;

#[derive(Debug, Clone, clap::Args)]
pub struct CalibrateArgs {
    /// Robot config (TOML) the recordings were made with; the built-in default humanoid without it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Trial recordings: MCAP files, or folders holding them (and their
    /// `trials/` folder), such as `learn --out` folders or the server's
    /// session folders.
    #[arg(long, num_args = 1.., required = true)]
    pub recordings: Vec<PathBuf>,
    /// Output folder: robot.toml, calibrated.urdf, calibration.json, calibration.html.
    #[arg(long)]
    pub out: PathBuf,
    /// Hold out every N-th recording (in name order) to check the fit; 0 holds none out.
    #[arg(long, default_value_t = 4)]
    pub holdout_every: usize,
    /// Samples taken from each recording (evenly spread; at most 2000).
    #[arg(long, default_value_t = 200)]
    pub samples_per_recording: usize,
    /// A parameter is identified only if this fraction of its effect is not
    /// explained by parameters identified before it (0 < t < 1).
    #[arg(long, default_value_t = ilc_core::calibration::CalibrationSettings::default().rank_tolerance)]
    pub rank_tolerance: f64,
    /// Keep the mocap registration as configured instead of identifying a correction to it.
    #[arg(long)]
    pub keep_registration: bool,
}

pub fn run(args: &CalibrateArgs) -> Result<()> {
    let robot = load_robot_from(&ConfigSource::from_arg(args.config.as_deref()))?;
    if args.samples_per_recording == 0 || args.samples_per_recording > MAX_SAMPLES_PER_RECORDING {
        return Err(format!(
            "--samples-per-recording must be 1..={MAX_SAMPLES_PER_RECORDING}, got {}",
            args.samples_per_recording
        )
        .into());
    }
    let paths = find_recordings(&args.recordings)?;
    let recordings = load_samples(&robot.model, &paths, args.samples_per_recording)?;
    let mut job = CalibrationJob {
        holdout_every: args.holdout_every,
        ..CalibrationJob::default()
    };
    job.settings.identify_registration = !args.keep_registration;
    if !(args.rank_tolerance > 0.0 && args.rank_tolerance < 1.0) {
        return Err(format!("--rank-tolerance must be between 0 and 1, got {}", args.rank_tolerance).into());
    }
    job.settings.rank_tolerance = args.rank_tolerance;
    let outcome = run_calibration(&robot.model, &recordings, &job)?;
    // One renderer for every figure of the report; without one, the report says why.
    let renderer = ilc_plot::Renderer::new().map_err(|e| e.to_string());
    let render = |fig: &ilc_plot::Figure| {
        let renderer = renderer.as_ref().map_err(Clone::clone)?;
        let img = renderer.render(fig).map_err(|e| e.to_string())?;
        Ok(img.to_png(fig.dpi))
    };
    let files = write_outputs(&robot, &outcome, &args.out, &render)?;
    let c = &outcome.calibration;
    let mm = |m: f64| m * 1000.0;
    println!(
        "{} recordings, {} samples; {} of {} parameters identified (condition {:.1}); {} outliers; {} in {:.2} s",
        recordings.len(),
        c.before.samples,
        c.rank,
        c.estimates.len(),
        c.condition,
        c.outliers,
        c.status.as_str(),
        outcome.seconds
    );
    println!(
        "fit residual:      {:.2} mm / {:.3}° rms  ->  {:.2} mm / {:.3}° rms",
        mm(c.before.rms_position_m),
        c.before.rms_rotation_rad.to_degrees(),
        mm(c.after.rms_position_m),
        c.after.rms_rotation_rad.to_degrees()
    );
    if let (Some(b), Some(a)) = (&outcome.held_out_before, &outcome.held_out_after) {
        println!(
            "held-out residual: {:.2} mm / {:.3}° rms  ->  {:.2} mm / {:.3}° rms",
            mm(b.rms_position_m),
            b.rms_rotation_rad.to_degrees(),
            mm(a.rms_position_m),
            a.rms_rotation_rad.to_degrees()
        );
    }
    println!(
        "wrote: {}, {}, {}, {}",
        files.robot_toml.display(),
        files.urdf.display(),
        files.json.display(),
        files.html.display()
    );
    Ok(())
}
