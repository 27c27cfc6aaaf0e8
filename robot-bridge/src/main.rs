//! `phri-bridge`: the robot bridge process. Runs the 1 kHz loop next to the robot (the
//! simulator or FRI) and exposes it on Zenoh under `phri/<robot>/`.

use clap::Parser;

fn main() -> std::process::ExitCode {
    match bridge::cli::run(bridge::cli::BridgeArgs::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // Through the subscriber `run` sets up first of all, under the library's target
            // (its filter's `bridge=info`).
            tracing::error!(target: "bridge", "{e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
