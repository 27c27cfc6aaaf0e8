//! How much the tracking error along the path stretches tau without interaction under the
//! paper's law taken literally (`timing.law = "synchronized"`), and what removes it:
//! feedforward of eq. (10), the friction disturbance, sensor noise, n_y.
//!
//! Run: `cargo run --release -p phri-sim --example tau_sensitivity`

use control::{TimingLaw, Vec3};
use sim::ArmParams;
use sim::scenario::{ScenarioConfig, ScenarioName, run};

fn main() {
    println!(
        "| variant | lag along path, mean (mm) | normal error, RMS (mm) | xi, mean | tau max (s) | duration (s) |"
    );
    println!("|---|---|---|---|---|---|");
    let mut base = ScenarioConfig::default();
    base.controller.timing.law = TimingLaw::Synchronized;
    let no_friction = ArmParams {
        friction_fraction: 0.0,
        ..base.arm
    };
    let perfect_sensor = ArmParams {
        force_noise: 0.0,
        force_bias: [0.0; 3],
        ..base.arm
    };
    let mut ff = base;
    ff.controller.impedance.feedforward = true;
    let variants: Vec<(&str, ScenarioConfig)> = vec![
        ("TABLE I, 5 % residual friction, 1.5 N noise", base),
        ("+ feedforward of (10)", ff),
        (
            "no friction",
            ScenarioConfig {
                arm: no_friction,
                ..base
            },
        ),
        (
            "no friction + feedforward",
            ScenarioConfig {
                arm: no_friction,
                ..ff
            },
        ),
        (
            "perfect force sensor",
            ScenarioConfig {
                arm: perfect_sensor,
                ..base
            },
        ),
        (
            "friction 10 %",
            ScenarioConfig {
                arm: ArmParams {
                    friction_fraction: 0.1,
                    ..base.arm
                },
                ..base
            },
        ),
        ("n_y = 1e4", {
            let mut c = base;
            c.controller.timing.n_y = 1e4;
            c
        }),
        ("n_y = 1e4 + feedforward", {
            let mut c = ff;
            c.controller.timing.n_y = 1e4;
            c
        }),
    ];
    for (name, config) in variants {
        let out = run(ScenarioName::Autonomous, &config);
        let rows = &out.cycles[0].rows;
        let moving: Vec<_> = rows.iter().filter(|r| r.vd.norm() > 5e-3).collect();
        let mut lag = 0.0;
        let mut normal = 0.0;
        let mut xi = 0.0;
        for r in &moving {
            let dir: Vec3 = r.vd / r.vd.norm();
            let e = r.p - r.pd;
            let along = e.dot(&dir);
            lag += -along;
            normal += (e - dir * along).norm_squared();
            xi += r.xi;
        }
        let n = moving.len().max(1) as f64;
        let tau_max = rows.iter().map(|r| r.tau).fold(0.0, f64::max);
        println!(
            "| {name} | {:.3} | {:.3} | {:.2} | {:.1} | {:.1} |",
            lag / n * 1e3,
            (normal / n).sqrt() * 1e3,
            xi / n,
            tau_max,
            out.cycles[0].duration()
        );
    }
}
