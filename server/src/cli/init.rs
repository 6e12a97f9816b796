//! `ilc-console init [<dir>]`: an editable copy of the built-in robot.

use std::path::{Path, PathBuf};

use super::anyhow_lite::Result;
use crate::config::{EMBEDDED_CONFIG, EMBEDDED_CUSTOM_TASK, EMBEDDED_IK_TARGETS, EMBEDDED_URDF};

#[derive(Debug, Clone, clap::Args)]
pub struct InitArgs {
    /// Folder to write into (created if missing).
    #[arg(default_value = ".")]
    pub dir: PathBuf,
    /// Overwrite files that exist.
    #[arg(long)]
    pub force: bool,
}

/// The files `init` writes: name in the folder, contents.
fn files() -> Vec<(&'static str, String)> {
    // In the copy the URDF sits beside the config.
    let config = EMBEDDED_CONFIG.replace(
        "urdf = \"../assets/humanoid/humanoid.urdf\"",
        "urdf = \"humanoid.urdf\"",
    );
    vec![
        ("robot.toml", config),
        ("humanoid.urdf", EMBEDDED_URDF.to_string()),
        ("custom_task.csv", EMBEDDED_CUSTOM_TASK.to_string()),
        ("ik_targets.csv", EMBEDDED_IK_TARGETS.to_string()),
    ]
}

pub fn run(args: &InitArgs) -> Result<()> {
    let files = files();
    let existing: Vec<PathBuf> = files
        .iter()
        .map(|(name, _)| args.dir.join(name))
        .filter(|p| p.exists())
        .collect();
    if !existing.is_empty() && !args.force {
        let list: Vec<String> = existing.iter().map(|p| p.display().to_string()).collect();
        return Err(format!("{} already exist; pass --force to overwrite them", list.join(", ")).into());
    }
    std::fs::create_dir_all(&args.dir).map_err(|e| format!("cannot create {}: {e}", args.dir.display()))?;
    for (name, text) in &files {
        let path = args.dir.join(name);
        // The config may hold the link's key (`key_hex`): owner only.
        super::tokens::write_private(&path, text.as_bytes())?;
        println!("wrote {}", path.display());
    }
    let config = display(&args.dir.join("robot.toml"));
    println!();
    println!("edit {config} (every key: docs/config.md), then:");
    println!("  ilc-console serve --config {config}");
    println!(
        "  ilc-console learn --config {config} --task {}",
        display(&args.dir.join("custom_task.csv"))
    );
    Ok(())
}

fn display(p: &Path) -> String {
    p.display().to_string()
}
