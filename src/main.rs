//! `phri`: the command-line tool of phri, a shared-control server for physical human-robot
//! interaction: with no subcommand (`phri up`) it starts the whole system on this machine;
//! subcommands train and replay DMPs offline, run the paper's experiments in the simulator,
//! play a KUKA controller, or run the bridge or the server alone.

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
