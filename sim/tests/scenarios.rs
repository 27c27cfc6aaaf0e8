//! Each scenario's headline figures, asserted with tolerances (docs/reproduction.md sets
//! them against the paper's).

use control::{TimingLaw, TrainOptions, Vec3, train};
use sim::scenario::{
    AutonomousFigures, Figures, RepairFigures, RetrainFigures, ScenarioConfig, ScenarioName,
    ScenarioOutput, TRACE_COLUMNS, TeachFigures, TraceRow, UserFigures, path_distance_rms,
    reference_demonstration, run, run_cycle,
};
use sim::{ArmParams, PlantKind, make_plant};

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

fn autonomous(out: &ScenarioOutput) -> AutonomousFigures {
    match out.summary.figures {
        Figures::Autonomous(f) => f,
        other => panic!("not the autonomous figures: {other:?}"),
    }
}

fn repair(out: &ScenarioOutput) -> RepairFigures {
    match out.summary.figures {
        Figures::Repair(f) => f,
        Figures::Retrain(f) => f.repair,
        other => panic!("not the repair figures: {other:?}"),
    }
}

fn retrain(out: &ScenarioOutput) -> RetrainFigures {
    match out.summary.figures {
        Figures::Retrain(f) => f,
        other => panic!("not the retrain figures: {other:?}"),
    }
}

fn user(out: &ScenarioOutput) -> UserFigures {
    match out.summary.figures {
        Figures::User(f) => f,
        other => panic!("not a user's figures: {other:?}"),
    }
}

fn teach(out: &ScenarioOutput) -> TeachFigures {
    match out.summary.figures {
        Figures::Teach(f) => f,
        other => panic!("not the teach figures: {other:?}"),
    }
}

fn with_law(mut c: ScenarioConfig, law: TimingLaw) -> ScenarioConfig {
    c.controller.timing.law = law;
    c
}

#[test]
fn autonomous_reaches_k_max_at_1_93_s_and_keeps_tau_at_tau_s_despite_friction() {
    for friction in [0.0, 0.05, 0.1] {
        let out = run(ScenarioName::Autonomous, &config(friction));
        let t = autonomous(&out).k_max_reached_s.expect("k reaches k_max");
        assert!(
            (t - 1.928).abs() < 0.015,
            "friction {friction}: k_max at {t} s"
        );
        assert_eq!(f64::from(u8::from(autonomous(&out).finished)), 1.0);
        assert!(autonomous(&out).goal_error_mm < 1.0);
        // The default (robust) law: tau and the cycle within 3 % of tau_s, whatever the
        // residual friction (the paper's Fig. 4b).
        let rows = &out.cycles[0].rows;
        let worst = rows
            .iter()
            .map(|r| (r.tau / 13.7 - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.03, "friction {friction}: tau off by {worst}");
        let d = autonomous(&out).duration_s;
        assert!((d / 13.7 - 1.0).abs() < 0.03, "friction {friction}: {d} s");
    }
    // The paper's literal law: without friction its flat tau; with 5 % residual friction the
    // lag along the path stretches tau (docs/reproduction.md).
    let out = run(
        ScenarioName::Autonomous,
        &with_law(config(0.0), TimingLaw::Synchronized),
    );
    assert!(
        autonomous(&out).tau_max_s < 13.7 * 1.1,
        "{:?}",
        out.summary.figures
    );
    assert!((autonomous(&out).duration_s - 13.7).abs() < 0.3);
    assert!(autonomous(&out).tracking_error_rms_mm < 1.0);
    let out = run(
        ScenarioName::Autonomous,
        &with_law(config(0.05), TimingLaw::Synchronized),
    );
    assert!(autonomous(&out).tau_max_s > 13.7 * 1.5);
}

#[test]
fn faster_and_slower_users_synchronize_tau() {
    for (name, ratio) in [
        (ScenarioName::FasterUser, 1.5),
        (ScenarioName::SlowerUser, 0.6),
    ] {
        for friction in [0.0, 0.05, 0.1] {
            let out = run(name, &config(friction));
            let measured = user(&out).tau_s_over_tau_mean;
            assert!(
                (measured / ratio - 1.0).abs() < 0.03,
                "{name}, friction {friction}: tau_s / tau = {measured}, user ratio {ratio}"
            );
            assert_eq!(
                f64::from(u8::from(user(&out).finished)),
                1.0,
                "{name}, friction {friction}"
            );
        }
        let out = run(name, &with_law(config(0.05), TimingLaw::Synchronized));
        let measured = user(&out).tau_s_over_tau_mean;
        assert!((measured / ratio - 1.0).abs() < 0.03, "literal law, {name}");
    }
}

/// The tank's books recomputed from the trace: every period's change is
/// `dt (1/2 e_dot^T D_d e_dot + beta k e^T e_dot)` of (17), from the measured error, its
/// rate and k, not from the tank's own report (D_d = 25 I, mu = 1 below the tank's top),
/// plus the orientation's `dt (1/2 d |w~|^2 + beta k_r e_r^T w~)` (d = 0.12 Nm s/rad), with
/// `e_r` from nalgebra's quaternion algebra.
fn assert_tank_books_balance(rows: &[TraceRow], dt: f64) {
    let mut worst: f64 = 0.0;
    let mut flow: f64 = 0.0;
    for w in rows.windows(2) {
        let r = &w[1];
        if r.tank <= 0.0 || r.tank >= 10.0 {
            continue;
        }
        let (e, e_dot) = (r.p - r.pd, r.v - r.vd);
        let (e_r, w_err) = ((r.q * r.q_d.inverse()).scaled_axis(), r.w - r.w_d);
        let power = 0.5 * 25.0 * e_dot.norm_squared()
            + r.beta * r.k * e.dot(&e_dot)
            + 0.5 * 0.12 * w_err.norm_squared()
            + r.beta * r.k_r * e_r.dot(&w_err);
        worst = worst.max((r.tank - w[0].tank - power * dt).abs());
        flow += (power * dt).abs();
    }
    assert!(flow > 0.0, "the tank exchanged energy");
    assert!(
        worst < 1e-9,
        "a period's change differs from (17) by {worst} J"
    );
}

#[test]
fn repair_holds_yields_and_recovers() {
    for friction in [0.0, 0.05, 0.10] {
        let out = run(ScenarioName::Repair, &config(friction));
        assert_eq!(f64::from(u8::from(repair(&out).finished)), 1.0);
        // The hold: the phase stops (the person's grip, felt by the touch detector under the
        // force dead band, closes the robust law's band and xi <= 0). Issue 11's figure: less
        // than 2 % of free motion in the hold's last second.
        let (x0, x1) = (repair(&out).phase_at_3_5_s, repair(&out).phase_at_4_5_s);
        let nominal = x0 * (1.0 - (-3.0f64 / 13.7).exp());
        assert!(
            x0 - x1 < 0.02 * nominal,
            "friction {friction}: phase moved {} during the hold, {nominal} in free motion",
            x0 - x1
        );
        // The stiffness falls while the user guides and is back at k_max by the end.
        assert!(repair(&out).k_min < 0.1 * 2000.0);
        assert_eq!(repair(&out).k_final, 2000.0);
        // The path was modified by several centimetres, and the duration grew.
        assert!(repair(&out).detour_peak_mm > 40.0);
        let d = repair(&out).duration_s;
        assert!(d > 13.7 + 0.5 && d < 20.0, "duration {d}");
        assert_tank_books_balance(&out.cycles[0].rows, 1e-3);
        assert!(repair(&out).tank_max_j > 0.04, "the tank stored energy");
    }
    // Every noise seed holds, not only the default one (before the touch detector, seeds 3
    // and 4 crept 6 %: their light grip stayed inside the dead band for over a second); and
    // without the detector (`touch_force = 0`) seed 3 does creep, so the check can fail.
    for seed in 1..=5 {
        let mut c = config(0.0);
        c.arm.seed = seed;
        let hold = |c: &ScenarioConfig| match run(ScenarioName::Repair, c).summary.figures {
            Figures::Repair(f) => f.hold_phase_percent,
            other => panic!("not the repair figures: {other:?}"),
        };
        let percent = hold(&c);
        assert!(
            percent < 2.0,
            "seed {seed}: the phase moved {percent} % of its free rate in the hold"
        );
        if seed == 3 {
            c.controller.timing.touch_force = 0.0;
            let without = hold(&c);
            assert!(
                without > 2.0,
                "seed 3 without the touch detector: {without} %"
            );
        }
    }
    // The paper's law with the stable discrete step: tau large during the hold, but at the
    // continuous law's value (hundreds of seconds), not the 75 476 s the old step produced.
    let out = run(
        ScenarioName::Repair,
        &with_law(config(0.0), TimingLaw::Synchronized),
    );
    let tau_max = repair(&out).tau_max_s;
    assert!(tau_max > 5.0 * 13.7 && tau_max < 50.0 * 13.7, "{tau_max}");
    // Every trace row has the documented columns.
    assert_eq!(out.cycles[0].rows[0].values().len(), TRACE_COLUMNS.len());
}

#[test]
fn retrain_cycle_2_reproduces_the_modified_path_and_its_timing() {
    for friction in [0.0, 0.05] {
        let out = run(ScenarioName::Retrain, &config(friction));
        assert_eq!(out.cycles.len(), 2);
        let rms = retrain(&out).cycle2_rms_to_cycle1_path_mm;
        assert!(
            rms < 3.0,
            "friction {friction}: cycle 2 is {rms} mm from the modified path"
        );
        assert!(retrain(&out).cycle2_rms_to_original_path_mm > 5.0 * rms.max(1.0));
        assert_eq!(f64::from(u8::from(retrain(&out).cycle2_finished)), 1.0);
        // Untouched, cycle 2 lasts what cycle 1 (the modified run it learned) lasted.
        let (d1, d2) = (out.cycles[0].duration(), out.cycles[1].duration());
        assert!((d2 / d1 - 1.0).abs() < 0.03, "{d1} s, then {d2} s");
    }
}

#[test]
fn five_untouched_cycles_each_retrained_from_the_last_keep_their_duration() {
    // The auto-retrain loop with nobody touching the arm, 5 % residual friction, defaults.
    let config = config(0.05);
    let demo = reference_demonstration(13.7);
    let mut model = train(&demo, &TrainOptions::default()).unwrap();
    let original: Vec<Vec3> = demo.positions().iter().step_by(10).copied().collect();
    let mut durations = Vec::new();
    for n in 0..5 {
        let mut plant = make_plant(config.plant, config.arm);
        let c = run_cycle(
            plant.as_mut(),
            model.clone(),
            config.controller,
            config.dt,
            None,
            3.0 * 13.7,
        );
        assert!(c.finished, "cycle {n}");
        durations.push(c.duration());
        let executed: Vec<Vec3> = c.rows.iter().step_by(10).map(|r| r.p).collect();
        let rms = path_distance_rms(&executed, &original) * 1e3;
        assert!(rms < 1.0, "cycle {n}: {rms} mm from the demonstrated path");
        model = train(&c.executed().unwrap(), &TrainOptions::default()).unwrap();
        assert!(
            (model.tau_s() / 13.7 - 1.0).abs() < 0.03,
            "cycle {n} retrained to tau_s = {}",
            model.tau_s()
        );
    }
    let drift = durations.last().unwrap() / durations[0] - 1.0;
    assert!(drift.abs() < 0.03, "durations {durations:?}");
}

#[test]
fn teach_records_a_demonstration_that_replays() {
    let out = run(ScenarioName::Teach, &config(0.05));
    assert!((teach(&out).samples as f64) >= 13_000.0);
    assert!(teach(&out).recorded_rms_to_intended_mm < 10.0);
    assert!(teach(&out).replay_rms_to_recorded_mm < 2.0);
    assert_eq!(f64::from(u8::from(teach(&out).replay_finished)), 1.0);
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
        (autonomous(&out).duration_s - 13.7).abs() < 0.5,
        "{:?}",
        out.summary.figures
    );
}

/// Issue 17's `reorient`: the person twists the tool by 30 degrees during the movement and
/// lets go. The rotational stiffness falls while the tool is turned and recovers, the tank
/// stays in bounds, and the DMP learned from the cycle's pose replays its orientation
/// profile within 1 degree RMS. The RMS is recomputed here from the two cycles' measured
/// orientations, not taken from the scenario's figures.
#[test]
fn reorient_yields_recovers_and_the_retrained_cycle_turns_the_same_way() {
    for friction in [0.0, ScenarioConfig::default().arm.friction_fraction] {
        let out = run(ScenarioName::Reorient, &config(friction));
        let f = match out.summary.figures {
            Figures::Reorient(f) => f,
            other => panic!("not the reorient figures: {other:?}"),
        };
        let r = ScenarioConfig::default().controller.rotation;
        assert!(f.finished && f.cycle2_finished, "{f:?}");
        assert!(f.k_r_at_grasp > 0.9 * r.k_max, "{f:?}");
        assert!(f.k_r_min < 0.1 * r.k_max, "{f:?}");
        assert!(f.k_r_final > 0.9 * r.k_max, "{f:?}");
        assert!(f.tank_min_j >= 0.0 && f.tank_max_j <= 10.0, "{f:?}");
        assert!(f.twist_peak_deg > 20.0, "{f:?}");
        let (c1, c2) = (&out.cycles[0], &out.cycles[1]);
        let n = c1.rows.len().min(c2.rows.len());
        let rms = (c1.rows[..n]
            .iter()
            .zip(&c2.rows[..n])
            .map(|(a, b)| (a.q * b.q.inverse()).angle().powi(2))
            .sum::<f64>()
            / n as f64)
            .sqrt()
            .to_degrees();
        assert!(
            rms < 1.0,
            "friction {friction}: cycle 2 is {rms} degrees RMS from cycle 1"
        );
        // Cycle 2 turns by itself: the orientation DMP, not a hand.
        assert!(c2.rows.iter().all(|r| r.mh == Vec3::zeros()));
        let start = c2.rows[0].q;
        let turn = c2
            .rows
            .iter()
            .map(|r| r.q.angle_to(&start))
            .fold(0.0, f64::max);
        assert!(
            turn.to_degrees() > 20.0,
            "cycle 2 turned by {} degrees",
            turn.to_degrees()
        );
    }
}
