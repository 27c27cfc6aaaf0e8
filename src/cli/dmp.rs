//! `phri dmp train` and `phri dmp rollout`.

use std::fs;
use std::path::{Path, PathBuf};

use clap::Subcommand;
use control::{Demonstration, DmpModel, DmpParams, TrainOptions, train_and_evaluate};

use super::{CliError, write_atomically};

#[derive(Debug, Subcommand)]
pub(super) enum DmpCommand {
    /// Learn a DMP from a demonstration CSV (header `t,x,y,z`, seconds and metres).
    Train {
        /// The demonstration.
        demo: PathBuf,
        /// Where to write the model JSON.
        #[arg(long)]
        out: PathBuf,
        /// Number of Gaussian kernels N.
        #[arg(long, default_value_t = DmpParams::default().kernels)]
        kernels: usize,
        /// Full width of the differentiation window, s.
        #[arg(long, default_value_t = TrainOptions::default().smoothing_window)]
        smoothing_window: f64,
    },
    /// Integrate a model with no interaction from t = 0 to tau_s; writes `t,x,y,z`.
    Rollout {
        /// The model JSON.
        model: PathBuf,
        /// Where to write the rollout CSV.
        #[arg(long)]
        out: PathBuf,
        /// Integration step, s.
        #[arg(long, default_value_t = 0.001)]
        dt: f64,
    },
}

pub(super) fn run(cmd: DmpCommand) -> Result<(), CliError> {
    match cmd {
        DmpCommand::Train {
            demo,
            out,
            kernels,
            smoothing_window,
        } => {
            let text = read(&demo)?;
            let demonstration = Demonstration::from_csv(&text)
                .map_err(|e| CliError::Input(format!("{}: {e}", demo.display())))?;
            let opts = TrainOptions {
                dmp: DmpParams {
                    kernels,
                    ..DmpParams::default()
                },
                smoothing_window,
            };
            let model = train_and_evaluate(&demonstration, &opts)
                .map_err(|e| CliError::Input(format!("--{}", cli_name(&e.to_string()))))?;
            write_atomically(&out, model.to_json().as_bytes())?;
            println!(
                "trained {} kernels on {} samples: tau_s = {:.3} s, rollout RMS error {:.3} mm -> {}",
                model.weights().len(),
                demonstration.len(),
                model.tau_s(),
                model.training().rms_error * 1e3,
                out.display()
            );
            Ok(())
        }
        DmpCommand::Rollout { model, out, dt } => {
            if !(dt.is_finite() && dt > 0.0 && dt <= 0.1) {
                return Err(CliError::Input(format!(
                    "--dt = {dt} is outside the allowed range (0, 0.1]"
                )));
            }
            let text = read(&model)?;
            let m = DmpModel::from_json(&text)
                .map_err(|e| CliError::Input(format!("{}: {e}", model.display())))?;
            let samples = m.rollout(dt, m.tau_s());
            let mut csv = String::with_capacity(samples.len() * 48);
            csv.push_str("t,x,y,z\n");
            for (t, y) in &samples {
                csv.push_str(&format!("{t:.6},{},{},{}\n", y.x, y.y, y.z));
            }
            write_atomically(&out, csv.as_bytes())?;
            println!("{} samples -> {}", samples.len(), out.display());
            Ok(())
        }
    }
}

/// Maps a parameter error from the library (`dmp.kernels = ...`) to the flag's name.
fn cli_name(msg: &str) -> String {
    msg.replacen("dmp.kernels", "kernels", 1)
        .replacen("smoothing_window", "smoothing-window", 1)
}

fn read(path: &Path) -> Result<String, CliError> {
    fs::read_to_string(path)
        .map_err(|e| CliError::Input(format!("{}: cannot read: {e}", path.display())))
}
