//! `phri-server`: the REST API, storage, recording and live stream (docs/server.md).

use clap::Parser;

fn main() -> std::process::ExitCode {
    match server::cli::run(server::cli::ServerArgs::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("phri-server: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}
