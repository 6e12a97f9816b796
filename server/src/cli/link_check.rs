//! `ilc-console link-check --config <file>`: the robot side's safety
//! requirements (docs/safety.md §4) checked against the configured link,
//! without commanding motion. Prints one line per requirement and fails
//! when any does.

use std::path::PathBuf;

use super::anyhow_lite::Result;
use super::hardware::{safety_limits, udp_link};
use crate::config::{ConfigSource, load_robot_from, load_server_from};
use crate::robot::SafeLink;
use crate::robot::link_check::{CheckOptions, check};

#[derive(Debug, clap::Args)]
pub struct LinkCheckArgs {
    /// The console's config: its `[server.robot_link]` names the robot.
    #[arg(long)]
    pub config: PathBuf,
    /// Print the findings as JSON instead of lines.
    #[arg(long)]
    pub json: bool,
    /// Also stream the measured position back as the command (the robot
    /// tracks without moving) before the hold and before the silence, so
    /// that the hold and the silence watchdog are seen to stop a tracking
    /// robot. Without it nothing but heartbeats and one hold is sent.
    #[arg(long)]
    pub track_in_place: bool,
}

pub fn run(args: &LinkCheckArgs) -> Result<()> {
    let source = ConfigSource::from_arg(Some(&args.config));
    let robot = load_robot_from(&source)?;
    let server = load_server_from(&source)?;
    // Its own session would end the session of a console driving the robot.
    if let Ok(dir) = super::serve::data_dir(None, &server)
        && let Some(holder) = crate::data_folder::holder(&dir)
    {
        return Err(format!(
            "a console ({holder}) is running on this config's data folder {} and may be driving the robot; \
             link-check would end its link session: stop the console first",
            dir.display()
        )
        .into());
    }
    println!("{}", super::serve::STOP_NOTICE);
    if args.track_in_place {
        println!(
            "link-check streams the measured position back as the command (no displacement), holds, and falls silent; keep the hardware emergency stop within reach."
        );
    } else {
        println!("link-check sends heartbeats and one hold only; keep the hardware emergency stop within reach.");
    }
    // The safety wrapper as for any trial: even the in-place commands of
    // `--track-in-place` pass the joint limits and the step bound.
    let udp = udp_link(&robot, &server).map_err(|e| format!("R1 fails: {e}"))?;
    let mut link = SafeLink::new(udp, safety_limits(&robot));
    let options = CheckOptions {
        track_in_place: args.track_in_place,
        ..CheckOptions::for_rate(server.control_rate_hz)
    };
    let findings = check(&mut link, &options);
    if args.json {
        println!("{}", serde_json::json!({ "findings": findings }));
    } else {
        for f in &findings {
            let verdict = if f.passed { "pass" } else { "FAIL" };
            println!(
                "{} {}: {verdict} ({})",
                f.requirement.code(),
                f.requirement.title(),
                f.detail
            );
        }
    }
    let failed: Vec<&str> = findings
        .iter()
        .filter(|f| !f.passed)
        .map(|f| f.requirement.code())
        .collect();
    if failed.is_empty() {
        println!("the robot meets every requirement link-check can observe (R4–R7 need a review: docs/safety.md)");
        Ok(())
    } else {
        Err(format!("the robot fails {}", failed.join(", ")).into())
    }
}
