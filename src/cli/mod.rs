//! Argument parsing and dispatch for the `phri` command.

mod dmp;
mod krc_sim;
mod ros2;
mod sim;
mod sim_study;
mod up;
mod zenoh;

use std::fmt;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;

use clap::{Parser, Subcommand};

/// phri: shared control of a robot arm with a person, after the paper in docs/.
#[derive(Debug, Parser)]
#[command(name = "phri", version, about)]
pub(crate) struct Args {
    /// Without a subcommand: `phri up`.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train and replay dynamical movement primitives offline.
    #[command(subcommand)]
    Dmp(dmp::DmpCommand),
    /// Run a simulated experiment of the paper; writes trace.csv, summary.json and figures.
    Sim(sim::SimArgs),
    /// Simulated KUKA KRC: the LWR4+ simulator on the controller's side of FRI 1.0 (UDP).
    KrcSim(krc_sim::KrcSimArgs),
    /// The robot bridge: the 1 kHz loop next to the robot (as `phri-bridge`).
    Bridge(bridge::cli::BridgeArgs),
    /// The server: REST, storage, recording, live stream (as `phri-server`).
    Server(server::cli::ServerArgs),
    /// The secured Zenoh profile: `phri zenoh init DIR` (TLS, passwords, access control).
    #[command(subcommand)]
    Zenoh(zenoh::ZenohCommand),
    /// The API token: `phri token rotate` writes a new one, which a running server takes
    /// within a second, refusing the old one from then on.
    #[command(subcommand)]
    Token(TokenCommand),
    /// ROS 2: `phri ros2 mcap RUN.mcap` writes a run in ROS 2's encoding (docs/ros2.md).
    #[command(subcommand)]
    Ros2(ros2::Ros2Command),
    /// The whole system on this machine: server, dashboard, Zenoh router and a simulated
    /// (or `--backend fri`) robot, with an example model. The default command.
    Up(up::UpArgs),
}

/// Runs the parsed command.
pub(crate) fn run(args: Args) -> Result<(), CliError> {
    match args
        .command
        .unwrap_or_else(|| Command::Up(up::UpArgs::default()))
    {
        Command::Up(args) => up::run(args),
        Command::Dmp(cmd) => dmp::run(cmd),
        Command::Sim(args) => sim::run_cli(args),
        Command::KrcSim(args) => krc_sim::run_cli(args),
        Command::Bridge(args) => bridge::cli::run(args).map_err(CliError::Other),
        Command::Server(args) => server::cli::run(args).map_err(CliError::Other),
        Command::Zenoh(cmd) => zenoh::run(cmd),
        Command::Ros2(cmd) => ros2::run(cmd),
        Command::Token(TokenCommand::Rotate { data_dir }) => {
            let token = server::rotate_token(&data_dir)
                .map_err(|e| CliError::Input(format!("--data-dir: {e}")))?;
            println!(
                "new API token in {}: {token}\n(a server on that directory takes it within a \
                 second and refuses the old one from then on; scripts and the dashboard need the \
                 new one)",
                data_dir.join("token").display()
            );
            Ok(())
        }
    }
}

/// `phri token`.
#[derive(Debug, Subcommand)]
enum TokenCommand {
    /// Write a new random token to DATA_DIR/token (mode 0600).
    Rotate {
        /// The server's data directory.
        #[arg(long, default_value = "data")]
        data_dir: std::path::PathBuf,
    },
}

/// The axes of a sweep, for its heat maps.
pub(crate) struct SweepAxes<'a> {
    /// The timing laws.
    pub laws: &'a [control::TimingLaw],
    /// Residual friction levels.
    pub frictions: &'a [f64],
    /// Gains n_y.
    pub n_ys: &'a [f64],
}

/// A failure with the exit code it maps to: 2 for bad input (the user can fix it),
/// 1 for everything else.
#[derive(Debug)]
pub(crate) enum CliError {
    /// The input file or an argument is invalid.
    Input(String),
    /// Something outside the input failed (a file could not be written).
    Other(anyhow::Error),
}

impl CliError {
    /// The process exit code for this error.
    pub(crate) fn exit_code(&self) -> u8 {
        match self {
            CliError::Input(_) => 2,
            CliError::Other(_) => 1,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Input(msg) => f.write_str(msg),
            CliError::Other(err) => write!(f, "{err:#}"),
        }
    }
}

impl From<anyhow::Error> for CliError {
    fn from(err: anyhow::Error) -> Self {
        CliError::Other(err)
    }
}

/// Writes through a temporary file in the same directory and renames it into place, so
/// a failure never leaves a half-written output.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), CliError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| CliError::Input(format!("{}: not a file name", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> anyhow::Result<()> {
        let mut f = fs::File::create(&tmp).with_context(|| format!("create {}", tmp.display()))?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path).with_context(|| format!("rename to {}", path.display()))?;
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(CliError::Other)
}
