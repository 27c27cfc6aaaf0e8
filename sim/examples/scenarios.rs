//! Runs every scenario and prints its headline figures.
//!
//! Run: `cargo run --release -p phri-sim --example scenarios [point-mass]`

use sim::PlantKind;
use sim::scenario::{ScenarioConfig, ScenarioName, run};

fn main() {
    let plant = if std::env::args().any(|a| a == "point-mass") {
        PlantKind::PointMass
    } else {
        PlantKind::Lwr4
    };
    let config = ScenarioConfig {
        plant,
        ..ScenarioConfig::default()
    };
    for name in ScenarioName::ALL {
        let start = std::time::Instant::now();
        let out = run(name, &config);
        let simulated: f64 = out.cycles.iter().map(|c| c.duration()).sum();
        println!(
            "## {name} ({:.1} s simulated in {:.2} s)",
            simulated,
            start.elapsed().as_secs_f64()
        );
        println!("  {:?}", out.summary.figures);
    }
}
