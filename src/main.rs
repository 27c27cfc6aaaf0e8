//! `phri`: the command-line tool of phri, a shared-control server for physical human-robot
//! interaction. Subcommands train and replay DMPs offline; later ones start the system.

mod cli;
mod plot;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Args::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("phri: {err:#}");
            ExitCode::from(err.exit_code())
        }
    }
}
