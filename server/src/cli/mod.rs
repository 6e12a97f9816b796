//! The `ilc-console` command line.

mod accounts;
pub mod calibrate;
mod cert;
mod doctor;
pub mod floor;
pub mod hardware;
mod ik;
mod init;
pub mod learn;
pub mod link_check;
pub mod robot_sim;
pub mod serve;
pub mod sweep;
pub mod tokens;
mod twin;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "ilc-console",
    version,
    about = "Operator console for task-space iterative learning control"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Solve target poses of the tool frame as one trajectory.
    Ik {
        /// Robot config (TOML); the built-in default humanoid without it.
        #[arg(long)]
        config: Option<PathBuf>,
        /// CSV with header x,y,z,qx,qy,qz,qw (m, unit quaternion), root frame.
        #[arg(long)]
        targets: PathBuf,
        /// Output CSV: joints (config order), status, position_error_m, orientation_error_rad.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run a whole learning session headless on the simulated robot.
    Learn(learn::LearnArgs),
    /// Calibrate the robot's kinematics from recorded trials (MCAP).
    Calibrate(calibrate::CalibrateArgs),
    /// Tune offline: learning sessions over laws, γ, cutoffs and seeds on the simulated robot, in parallel.
    Sweep(sweep::SweepArgs),
    /// Measure the repeatability floor: one command repeated unchanged on the simulated robot.
    Floor(floor::FloorArgs),
    /// Run the operator console server (the default command).
    Serve(serve::ServeArgs),
    /// Run the simulated robot as its own process (UDP robot link, NatNet mocap).
    RobotSim(robot_sim::RobotSimArgs),
    /// Write an editable copy of the default robot (config, URDF, an example task).
    Init(init::InitArgs),
    /// Check the robot side of the configured link against the safety manual's requirements (no motion).
    LinkCheck(link_check::LinkCheckArgs),
    /// Check this machine: graphics for plots, real-time scheduling, the data folder, the config.
    Doctor(doctor::DoctorArgs),
    /// Write a self-signed certificate and key for HTTPS on a lab network.
    Cert(cert::CertArgs),
    /// People who sign in: add, list, remove, passwd.
    #[command(subcommand)]
    User(accounts::UserCommand),
    /// Tokens for scripts: add, list, remove.
    #[command(subcommand)]
    Token(accounts::TokenCommand),
}

/// Runs a parsed command line; errors are reported by `main`.
pub fn run(cli: Cli) -> anyhow_lite::Result<()> {
    let command = cli.command.unwrap_or(Command::Serve(serve::ServeArgs {
        config: None,
        bind: None,
        data_dir: None,
        pacing: None,
    }));
    match command {
        Command::Serve(args) => serve::serve(&args),
        Command::RobotSim(args) => robot_sim::robot_sim(&args),
        Command::Ik { config, targets, out } => ik::run(config.as_deref(), &targets, &out),
        Command::Learn(args) => learn::run(&args),
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Floor(args) => floor::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Init(args) => init::run(&args),
        Command::Doctor(args) => doctor::run(&args),
        Command::LinkCheck(args) => link_check::run(&args),
        Command::Cert(args) => cert::run(&args),
        Command::User(command) => accounts::user(&command),
        Command::Token(command) => accounts::token(&command),
    }
}

/// A tiny boxed-error result, enough for a CLI that prints and exits.
pub mod anyhow_lite {
    pub type Result<T> = std::result::Result<T, Box<dyn std::error::Error + Send + Sync>>;
}
