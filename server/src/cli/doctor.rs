//! `ilc-console doctor`: what this machine offers the console, item by item.

use std::path::PathBuf;

use super::anyhow_lite::Result;
use crate::config::{ConfigSource, load_robot_from, load_server_from};
use crate::control::{RealtimeRequest, enter_realtime};

#[derive(Debug, Clone, clap::Args)]
pub struct DoctorArgs {
    /// Robot config (TOML); the built-in default humanoid without it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The data folder to check (as `serve --data-dir`).
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
}

pub fn run(args: &DoctorArgs) -> Result<()> {
    let mut problems = 0;
    let source = ConfigSource::from_arg(args.config.as_deref());
    match load_robot_from(&source) {
        Ok(r) => println!(
            "config:      ok, {} ({} controlled joints, tool on {})",
            source.describe(),
            r.model.dof(),
            r.model.end_effector_link()
        ),
        Err(e) => {
            problems += 1;
            println!("config:      FAILED, {}: {e}", source.describe());
        }
    }
    match ilc_plot::Renderer::new() {
        Ok(r) => println!("plots:       ok, graphics adapter {}", r.adapter()),
        Err(e) => {
            problems += 1;
            println!("plots:       FAILED, {e}");
        }
    }
    // Asked on a throwaway thread: the answer is the OS's, nothing stays changed.
    let rt = std::thread::spawn(|| {
        enter_realtime(&RealtimeRequest {
            lock_memory: false,
            ..RealtimeRequest::default()
        })
    })
    .join()
    .map_err(|_| "the real-time check panicked")?;
    match (&rt.scheduling[..], &rt.fallback_reason) {
        ("fifo", _) => println!(
            "real time:   ok, SCHED_FIFO permitted (priority {})",
            rt.priority.unwrap_or(0)
        ),
        (_, reason) => println!(
            "real time:   not permitted ({}); the control thread would run on the normal scheduler",
            reason.as_deref().unwrap_or("unknown")
        ),
    }
    let server = load_server_from(&source).unwrap_or_default();
    match super::serve::data_dir(args.data_dir.as_deref(), &server) {
        Ok(dir) => {
            let probe = crate::config::create_private_dir(&dir).and_then(|_| {
                let p = dir.join(".ilc-console-doctor");
                std::fs::write(&p, b"ok")?;
                std::fs::remove_file(&p)
            });
            match probe {
                Ok(()) => println!("data folder: ok, {} is writable", dir.display()),
                Err(e) => {
                    problems += 1;
                    println!("data folder: FAILED, {} is not writable: {e}", dir.display());
                }
            }
        }
        Err(e) => {
            problems += 1;
            println!("data folder: FAILED, {e}");
        }
    }
    if problems > 0 {
        return Err(format!("{problems} problem(s) found").into());
    }
    Ok(())
}
