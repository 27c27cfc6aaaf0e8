//! `phri ros2 mcap RUN.mcap`: a run's MCAP file in ROS 2's encoding, offline, as
//! `GET /api/runs/{id}/mcap?encoding=ros2` serves it (docs/ros2.md).

use std::path::PathBuf;

use clap::{Args, Subcommand};
use contract::RobotId;

use super::{CliError, write_atomically};

#[derive(Debug, Subcommand)]
pub(super) enum Ros2Command {
    /// Write a run's MCAP file (as the server records it, in its data directory's runs/)
    /// again in ROS 2's encoding: `ros2msg` schemas, `cdr` messages, the ROS 2 topics.
    Mcap(McapArgs),
}

#[derive(Debug, Args)]
pub(super) struct McapArgs {
    /// The run's MCAP file.
    input: PathBuf,
    /// Where to write it; default: beside the input, `.ros2.mcap` for `.mcap`.
    #[arg(short, long)]
    output: Option<PathBuf>,
}

pub(super) fn run(cmd: Ros2Command) -> Result<(), CliError> {
    let Ros2Command::Mcap(a) = cmd;
    let input = a.input.display().to_string();
    let meta = server::record::read_metadata(&a.input)
        .map_err(|e| CliError::Input(format!("{input}: {e} (not a run's MCAP file)")))?;
    let robot = meta
        .get("robot")
        .ok_or_else(|| CliError::Input(format!("{input}: its phri.run metadata names no robot")))?;
    let robot = RobotId::new(robot).map_err(|e| CliError::Input(format!("{input}: {e}")))?;
    let samples = server::record::read_states(&a.input)
        .map_err(|e| CliError::Input(format!("{input}: {e}")))?;
    let bytes = server::record::ros2_mcap(&robot, &samples)?;
    let output = a.output.unwrap_or_else(|| {
        let stem = input.strip_suffix(".mcap").unwrap_or(&input);
        PathBuf::from(format!("{stem}.ros2.mcap"))
    });
    write_atomically(&output, &bytes)?;
    println!(
        "{}: {} samples of {robot} in ROS 2's encoding",
        output.display(),
        samples.len()
    );
    Ok(())
}
