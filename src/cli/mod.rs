//! Argument parsing and dispatch for the `phri` command.

mod dmp;

use std::fmt;

use clap::{Parser, Subcommand};

/// phri: shared control of a robot arm with a person, after the paper in docs/.
#[derive(Debug, Parser)]
#[command(name = "phri", version, about)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train and replay dynamical movement primitives offline.
    #[command(subcommand)]
    Dmp(dmp::DmpCommand),
}

/// Runs the parsed command.
pub fn run(args: Args) -> Result<(), CliError> {
    match args.command {
        Command::Dmp(cmd) => dmp::run(cmd),
    }
}

/// A failure with the exit code it maps to: 2 for bad input (the user can fix it),
/// 1 for everything else.
#[derive(Debug)]
pub enum CliError {
    /// The input file or an argument is invalid.
    Input(String),
    /// Something outside the input failed (a file could not be written).
    Other(anyhow::Error),
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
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
