//! Each scenario's headline figures, asserted with tolerances (docs/reproduction.md sets
//! them against the paper's).

use sim::scenario::{ScenarioConfig, ScenarioName, TRACE_COLUMNS, run};
use sim::{ArmParams, PlantKind};

fn config(friction: f64) -> ScenarioConfig {
    let base = ScenarioConfig::default();
    ScenarioConfig {
        arm: ArmParams {
            friction_fraction: friction,
            ..base.arm
        },
        ..base
    }
}

fn figure(out: &sim::scenario::ScenarioOutput, name: &str) -> f64 {
    *out.summary
        .figures
        .get(name)
        .unwrap_or_else(|| panic!("no figure {name}: {:?}", out.summary.figures))
}

#[test]
fn autonomous_reaches_k_max_at_1_93_s_and_without_friction_keeps_tau_at_tau_s() {
    for friction in [0.05, 0.0] {
        let out = run(ScenarioName::Autonomous, &config(friction));
        let t = figure(&out, "k_max_reached_s");
        assert!(
            (t - 1.928).abs() < 0.015,
            "friction {friction}: k_max at {t} s"
        );
        assert_eq!(figure(&out, "finished"), 1.0);
        assert!(figure(&out, "goal_error_mm") < 1.0);
    }
    // Without residual friction (KUKA's compensation taken as perfect) the paper's flat tau.
    let out = run(ScenarioName::Autonomous, &config(0.0));
    assert!(
        figure(&out, "tau_max_s") < 13.7 * 1.1,
        "{:?}",
        out.summary.figures
    );
    assert!((figure(&out, "duration_s") - 13.7).abs() < 0.3);
    assert!(figure(&out, "tracking_error_rms_mm") < 1.0);
    // With 5 % residual friction the lag along the path stretches tau (docs/reproduction.md).
    let out = run(ScenarioName::Autonomous, &config(0.05));
    assert!(figure(&out, "tau_max_s") > 13.7 * 1.5);
}

#[test]
fn faster_and_slower_users_synchronize_tau() {
    for (name, ratio) in [
        (ScenarioName::FasterUser, 1.5),
        (ScenarioName::SlowerUser, 0.6),
    ] {
        let out = run(name, &config(0.05));
        let measured = figure(&out, "tau_s_over_tau_mean");
        assert!(
            (measured / ratio - 1.0).abs() < 0.1,
            "{name}: tau_s / tau = {measured}, user ratio {ratio}"
        );
    }
}

#[test]
fn repair_holds_yields_and_recovers() {
    let out = run(ScenarioName::Repair, &config(0.0));
    assert_eq!(figure(&out, "finished"), 1.0);
    // The hold: tau very large, the phase (nearly) stopped.
    assert!(figure(&out, "tau_max_s") > 100.0 * 13.7);
    let (x0, x1) = (
        figure(&out, "phase_at_3_5_s"),
        figure(&out, "phase_at_4_5_s"),
    );
    let nominal = x0 * (1.0 - (-3.0f64 / 13.7).exp());
    assert!(
        x0 - x1 < 0.25 * nominal,
        "phase moved {} during the hold",
        x0 - x1
    );
    // The stiffness falls while the user guides and is back at k_max by the end.
    assert!(figure(&out, "k_min") < 0.1 * 2000.0);
    assert_eq!(figure(&out, "k_final"), 2000.0);
    // The path was modified by several centimetres, and the duration grew.
    assert!(figure(&out, "detour_peak_mm") > 40.0);
    let d = figure(&out, "duration_s");
    assert!(d > 13.7 + 0.5 && d < 20.0, "duration {d}");
    let tank = (figure(&out, "tank_min_j"), figure(&out, "tank_max_j"));
    assert!(tank.0 >= 0.0 && tank.1 <= 10.0 && tank.1 > 0.04, "{tank:?}");
    // Every trace row has the documented columns.
    assert_eq!(out.cycles[0].rows[0].values().len(), TRACE_COLUMNS.len());
}

#[test]
fn retrain_cycle_2_reproduces_the_modified_path() {
    for friction in [0.0, 0.05] {
        let out = run(ScenarioName::Retrain, &config(friction));
        assert_eq!(out.cycles.len(), 2);
        assert_eq!(figure(&out, "new_tau_s"), out.cycles[0].duration());
        let rms = figure(&out, "cycle2_rms_to_cycle1_path_mm");
        assert!(
            rms < 3.0,
            "friction {friction}: cycle 2 is {rms} mm from the modified path"
        );
        assert!(figure(&out, "cycle2_rms_to_original_path_mm") > 5.0 * rms.max(1.0));
        assert_eq!(figure(&out, "cycle2_finished"), 1.0);
    }
}

#[test]
fn teach_records_a_demonstration_that_replays() {
    let out = run(ScenarioName::Teach, &config(0.05));
    assert!(figure(&out, "samples") >= 13_000.0);
    assert!(figure(&out, "recorded_rms_to_intended_mm") < 10.0);
    assert!(figure(&out, "replay_rms_to_recorded_mm") < 2.0);
    assert_eq!(figure(&out, "replay_finished"), 1.0);
}

#[test]
fn the_point_mass_plant_runs_every_scenario() {
    let config = ScenarioConfig {
        plant: PlantKind::PointMass,
        ..ScenarioConfig::default()
    };
    for name in ScenarioName::ALL {
        let out = run(name, &config);
        assert!(!out.cycles.is_empty());
        for c in &out.cycles {
            assert!(
                c.rows
                    .iter()
                    .all(|r| r.values().iter().all(|v| v.is_finite())),
                "{name}"
            );
        }
    }
    let out = run(ScenarioName::Autonomous, &config);
    assert!(
        (figure(&out, "duration_s") - 13.7).abs() < 0.5,
        "{:?}",
        out.summary.figures
    );
}
