//! Prints how the differentiation window trades noise against bias: rollout RMS error
//! against the clean path for clean and noisy demonstrations of a slow and a fast movement.
//!
//! Run: `cargo run --release -p phri-control --example smoothing_window`

#[path = "../tests/common/mod.rs"]
mod common;

use control::{TrainOptions, rms_error, train};

fn main() {
    println!(
        "| window (s) | 13.7 s clean | 13.7 s, 0.2 mm noise | 2 s clean | 2 s, 0.2 mm noise |"
    );
    println!("|---|---|---|---|---|");
    for window in [0.02, 0.04, 0.1, 0.2, 0.3] {
        let opts = TrainOptions {
            smoothing_window: window,
            ..TrainOptions::default()
        };
        let mut cells = Vec::new();
        for duration in [13.7, 2.0] {
            let clean = common::demonstration(duration, 1000.0, 0.0);
            for noise in [0.0, 2e-4] {
                let demo = common::demonstration(duration, 1000.0, noise);
                let model = train(&demo, &opts).expect("valid options");
                cells.push(format!("{:.3} mm", rms_error(&model, &clean) * 1e3));
            }
        }
        println!("| {window} | {} |", cells.join(" | "));
    }
}
