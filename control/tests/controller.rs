//! The composed controller: the paper's headline behaviours and its invariants.

mod common;

use control::{
    ControlInput, ControlOutput, Controller, ControllerParams, DmpModel, StepStatus, TankParams,
    TankSwitching, TimingLaw, TrainOptions, ValidParams, Vec3, train,
};
use proptest::prelude::*;

const DT: f64 = 1e-3;

fn model(duration: f64) -> DmpModel {
    train(
        &common::demonstration(duration, 1000.0, 0.0),
        &TrainOptions::default(),
    )
    .unwrap()
}

fn input(p: Vec3, v: Vec3, f_ext: Vec3) -> ControlInput {
    ControlInput {
        p,
        v,
        f_ext,
        dt: DT,
        model: None,
        pose: None,
    }
}

/// Runs `steps` periods with the robot placed at `offset(reference)` each period.
fn run_with(
    c: &mut Controller,
    steps: usize,
    mut robot: impl FnMut(&control::Reference) -> (Vec3, Vec3),
) -> Vec<ControlOutput> {
    (0..steps)
        .map(|_| {
            let r = c.reference();
            let (p, v) = robot(&r);
            c.step(&input(p, v, Vec3::zeros()))
        })
        .collect()
}

#[test]
fn stiffness_reaches_k_max_after_1_928_s_with_perfect_tracking() {
    let mut c = Controller::new(model(13.7), ValidParams::default()).unwrap();
    let out = run_with(&mut c, 3000, |r| (r.y, r.y_dot));
    let first = out.iter().position(|o| o.k >= 2000.0).unwrap();
    let t = first as f64 * DT;
    let expected = 2.0
        * ((2000f64.sqrt() - 1000f64.sqrt())
            - 5.0 * ((2000f64.sqrt() + 5.0) / (1000f64.sqrt() + 5.0)).ln())
        / 12.0;
    assert!(
        (t - expected).abs() <= DT,
        "k_max at {t} s, expected {expected} s"
    );
    assert_eq!(out[0].k, 1000.0);
}

#[test]
fn k_reaches_k_max_in_free_motion_under_realistic_force_sensor_noise() {
    // The LWR4+'s estimate: a bias of a few newtons and about 1.5 N of noise per axis.
    let mut c = Controller::new(model(13.7), ValidParams::default()).unwrap();
    let mut seed = 42u64;
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * 3f64.sqrt()
    };
    let bias = Vec3::new(1.5, -1.0, 2.0);
    let mut reached = None;
    for i in 0..4000 {
        let r = c.reference();
        let noise = Vec3::new(uniform(), uniform(), uniform()) * 1.5;
        let o = c.step(&input(r.y, r.y_dot, bias + noise));
        if o.k >= 2000.0 && reached.is_none() {
            reached = Some(i);
        }
    }
    let reached = reached.expect("k never reached k_max under sensor noise");
    assert!(
        reached <= 1930,
        "reached k_max only after {reached} periods"
    );
    // Without conditioning the same noise holds k far below k_max.
    let mut raw = ControllerParams::default();
    raw.force_filter.cutoff_hz = 0.0;
    raw.force_filter.dead_band = 0.0;
    let mut c = Controller::new(model(13.7), ValidParams::new(raw).unwrap()).unwrap();
    let out = run_with(&mut c, 4000, |r| (r.y, r.y_dot));
    assert!(
        out.last().unwrap().k >= 2000.0,
        "zero force still reaches k_max"
    );
    let mut c = Controller::new(model(13.7), ValidParams::new(raw).unwrap()).unwrap();
    let mut last = 0.0;
    for _ in 0..4000 {
        let r = c.reference();
        last = c.step(&input(r.y, r.y_dot, bias)).k;
    }
    // k settles where (14) vanishes, k_c lambda_2 / |bias| = 700 / 2.69 = 260 N/m.
    assert!(
        last < 300.0,
        "a raw 2.7 N bias should hold k down, got {last}"
    );
}

#[test]
fn perfect_tracking_keeps_tau_at_tau_s_and_the_phase_reaches_exp_minus_a_x() {
    let mut c = Controller::new(model(13.7), ValidParams::default()).unwrap();
    let out = run_with(&mut c, 13_700, |r| (r.y, r.y_dot));
    for o in &out {
        assert!((o.tau - 13.7).abs() < 13.7 * 1e-5, "tau = {}", o.tau);
        assert!((o.xi - 1.0).abs() < 1e-9);
        assert_eq!(o.status, StepStatus::Ok);
    }
    // After 13 700 periods of 1 ms the phase is exp(-a_x), up to the eps in (5).
    let x = c.phase();
    assert!((x / (-3.0f64).exp() - 1.0).abs() < 1e-4, "phase {x}");
    // And the movement finishes within a few periods of there.
    let more = run_with(&mut c, 2000, |r| (r.y, r.y_dot));
    assert!(more.iter().any(|o| o.finished));
}

fn params_with(law: TimingLaw) -> ControllerParams {
    let mut p = ControllerParams::default();
    p.timing.law = law;
    p
}

#[test]
fn leading_shortens_tau_and_lagging_lengthens_it() {
    // The literal law reacts to 0.2 mm; the robust law ignores it (inside its 3 mm band)
    // and reacts to 0.2 mm beyond the band as the literal law does to 0.2 mm.
    let m = model(13.7);
    for (law, offset, reacts) in [
        (TimingLaw::Synchronized, 2e-4, true),
        (TimingLaw::Robust, 2e-4, false),
        (TimingLaw::Robust, 3.2e-3, true),
    ] {
        let mut lead =
            Controller::new(m.clone(), ValidParams::new(params_with(law)).unwrap()).unwrap();
        let mut lag =
            Controller::new(m.clone(), ValidParams::new(params_with(law)).unwrap()).unwrap();
        // Let the reference get going, then place the robot ahead / behind along y_dot.
        run_with(&mut lead, 2000, |r| (r.y, r.y_dot));
        run_with(&mut lag, 2000, |r| (r.y, r.y_dot));
        let along = |r: &control::Reference, d: f64| {
            let dir = r.y_dot / r.y_dot.norm().max(1e-12);
            (r.y + dir * d, r.y_dot)
        };
        let lead_out = run_with(&mut lead, 50, |r| along(r, offset));
        let lag_out = run_with(&mut lag, 50, |r| along(r, -offset));
        let (a, b) = (lead_out.last().unwrap(), lag_out.last().unwrap());
        if reacts {
            assert!(
                a.xi > 1.0 && a.tau < 13.7 * 0.9,
                "{law:?} lead {offset}: xi {} tau {}",
                a.xi,
                a.tau
            );
            assert!(
                b.xi < 1.0 && b.tau > 13.7 * 1.1,
                "{law:?} lag {offset}: xi {} tau {}",
                b.xi,
                b.tau
            );
        } else {
            assert!(
                a.xi == 1.0 && b.xi == 1.0 && (a.tau - 13.7).abs() < 1e-4,
                "{law:?} {offset}: xi {} / {}, tau {}",
                a.xi,
                b.xi,
                a.tau
            );
        }
    }
}

/// Holds the robot where the reference is after 3 s for 1000 periods, pushing with 30 N;
/// the phase's progress over the last 500 of them, held and in free motion.
fn hold(law: TimingLaw) -> (Controller, ControlOutput, f64, f64) {
    let mut c = Controller::new(model(13.7), ValidParams::new(params_with(law)).unwrap()).unwrap();
    run_with(&mut c, 3000, |r| (r.y, r.y_dot));
    let mut free = c.clone();
    let held = c.reference().y;
    let mut last = None;
    for _ in 0..500 {
        c.step(&input(held, Vec3::zeros(), Vec3::new(0.0, 0.0, 30.0)));
    }
    let x_before = c.phase();
    run_with(&mut free, 500, |r| (r.y, r.y_dot));
    let free_start = free.phase();
    for _ in 0..500 {
        last = Some(c.step(&input(held, Vec3::zeros(), Vec3::new(0.0, 0.0, 30.0))));
    }
    run_with(&mut free, 500, |r| (r.y, r.y_dot));
    let (held_progress, free_progress) = (x_before - c.phase(), free_start - free.phase());
    (c, last.unwrap(), held_progress, free_progress)
}

#[test]
fn a_hold_stops_the_phase_and_a_push_drops_the_stiffness() {
    // The robust law: once the lag passes the band (+ tau_s / (n_y |z|)), xi <= 0 and the
    // phase stops.
    let (_, o, held, free) = hold(TimingLaw::Robust);
    assert!(
        held < 0.02 * free,
        "the phase moved on: {held} against {free} in free motion"
    );
    // A steady push F settles k where w of (14) vanishes, k = k_c lambda_2 / |F| (1 - |e| / lambda_1),
    // about 28 N/m for the 25 N left after the dead band: far below k_max = 2000.
    assert!(o.k < 100.0, "k = {}", o.k);
}

#[test]
fn the_literal_law_settles_at_its_fixed_point_in_a_hold() {
    // With y_dot = z / tau in (6), tau settles where (5) vanishes: tau = tau_s - n_y e^T z
    // (over 1 + eps), computed here from the controller's error and the DMP's z = tau y_dot.
    let (c, o, held, free) = hold(TimingLaw::Synchronized);
    let z = o.v_d * o.tau;
    let fixed = (13.7 - 1e5 * o.e.dot(&z)) / (1.0 + 1e-6);
    assert!(
        (c.tau() / fixed - 1.0).abs() < 0.01,
        "tau {} against the fixed point {fixed}",
        c.tau()
    );
    assert!(o.tau > 5.0 * 13.7, "tau during a hold {}", o.tau);
    // The phase slows but does not stop: the paper's law lets it creep on.
    assert!(held < 0.3 * free && held > 0.0, "{held} against {free}");
}

#[test]
fn invalid_input_yields_damping_only_and_leaves_the_state_alone() {
    let mut c = Controller::new(model(3.0), ValidParams::default()).unwrap();
    run_with(&mut c, 100, |r| (r.y, r.y_dot));
    let (x, tau, k, tank) = (c.phase(), c.tau(), c.k(), c.tank_energy());
    let v = Vec3::new(0.1, 0.0, 0.0);
    let bad = [
        input(Vec3::new(f64::NAN, 0.0, 0.0), v, Vec3::zeros()),
        input(Vec3::zeros(), v, Vec3::new(0.0, f64::INFINITY, 0.0)),
        ControlInput {
            dt: 0.0,
            ..input(Vec3::zeros(), v, Vec3::zeros())
        },
        ControlInput {
            dt: f64::NAN,
            ..input(Vec3::zeros(), v, Vec3::zeros())
        },
        ControlInput {
            dt: 1.0,
            ..input(Vec3::zeros(), v, Vec3::zeros())
        },
    ];
    for b in bad {
        let o = c.step(&b);
        assert_eq!(o.status, StepStatus::InvalidInput);
        assert_eq!(o.f_c, Vec3::new(-2.5, 0.0, 0.0));
        assert_eq!(o.u_c, Vec3::zeros());
        assert!(!o.finished);
    }
    let o = c.step(&input(
        Vec3::zeros(),
        Vec3::new(f64::NAN, 0.0, 0.0),
        Vec3::zeros(),
    ));
    assert_eq!(o.f_c, Vec3::zeros());
    assert_eq!(
        (c.phase(), c.tau(), c.k(), c.tank_energy()),
        (x, tau, k, tank)
    );
}

#[test]
fn set_params_keeps_progress_and_never_raises_stiffness() {
    let mut c = Controller::new(model(3.0), ValidParams::default()).unwrap();
    run_with(&mut c, 500, |r| (r.y, r.y_dot));
    let x = c.phase();
    let mut p = ControllerParams::default();
    p.stiffness.k_max = 800.0;
    p.stiffness.k_init = 500.0;
    c.set_params(ValidParams::new(p).unwrap()).unwrap();
    assert_eq!(c.k(), 800.0);
    assert_eq!(c.phase(), x);
    p.stiffness.k_max = -1.0;
    let err = ValidParams::new(p).unwrap_err();
    assert_eq!(err.field, "stiffness.k_max");
    assert_eq!(
        c.params().stiffness.k_max,
        800.0,
        "a rejected change must change nothing"
    );
}

fn arb_vec(scale: f64) -> impl Strategy<Value = Vec3> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(move |(a, b, c)| Vec3::new(a, b, c) * scale)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Random errors, error velocities and forces up to 200 N from random stiffness and
    /// tank states: the tank stays in [0, p_max], k in [0, k_max], everything finite.
    #[test]
    fn tank_and_stiffness_stay_in_their_ranges(
        k_init in 0.0..2000.0f64,
        tank_init in 0.0..10.0f64,
        smooth in any::<bool>(),
        seq in prop::collection::vec((arb_vec(0.2), arb_vec(2.0), arb_vec(200.0)), 1..60),
    ) {
        let mut params = ControllerParams::default();
        params.stiffness.k_init = k_init;
        params.tank = TankParams {
            initial: tank_init,
            switching: if smooth {
                TankSwitching::Smooth { band_low: 0.01, band_high: 0.5, band_power: 1e-3 }
            } else {
                TankSwitching::Hard
            },
            ..TankParams::default()
        };
        static MODEL: std::sync::OnceLock<DmpModel> = std::sync::OnceLock::new();
        let m = MODEL.get_or_init(|| model(2.0)).clone();
        let mut c = Controller::new(m, ValidParams::new(params).unwrap()).unwrap();
        let d = params.impedance.damping();
        for (e, e_dot, f) in seq {
            let r = c.reference();
            let (before, k) = (c.tank_energy(), c.k());
            let o = c.step(&input(r.y + e, r.y_dot + e_dot, f));
            prop_assert!(o.tank_energy >= 0.0 && o.tank_energy <= 10.0, "tank {}", o.tank_energy);
            prop_assert!(o.k >= 0.0 && o.k <= 2000.0);
            prop_assert!(c.k() >= 0.0 && c.k() <= 2000.0);
            prop_assert!((0.0..=1.0).contains(&o.beta));
            prop_assert!(o.tau.is_finite() && o.tau > 0.0);
            for v in [o.p_d, o.v_d, o.a_d, o.f_c, o.u_c, o.f_cond] {
                prop_assert!(v.iter().all(|c| c.is_finite()), "non-finite output {:?}", o);
            }
            // The books, recomputed from what the test put in (e, e_dot, k before the step)
            // with eqs. (16)-(17), not from the tank's report of its powers: it stores half
            // the damping power e_dot^T D e_dot (times mu) and pays beta k e^T e_dot. beta is
            // read off the command, u_c = -beta k e (16), which the tank does not write.
            let damping_power = e_dot.dot(&d.component_mul(&e_dot));
            let stiffness_power = k * e.dot(&e_dot);
            let beta = if k * e.norm() > 1e-9 { -o.u_c.dot(&e) / (k * e.norm_squared()) } else { o.beta };
            prop_assert!((beta - o.beta).abs() <= 1e-9, "beta {} from u_c, {} reported", beta, o.beta);
            let mu = if smooth { o.mu } else { 1.0 };
            let available = before + 0.5 * mu * damping_power * DT;
            // The stiffness term never takes more than the tank held plus what damping added.
            // (Relative 1e-12: the test multiplies in another order than the tank does.)
            prop_assert!(-beta * stiffness_power * DT <= available * (1.0 + 1e-12), "took {} of {}", -beta * stiffness_power * DT, available);
            let expected = (available + beta * stiffness_power * DT).clamp(0.0, 10.0);
            prop_assert!((o.tank_energy - expected).abs() <= 1e-9, "tank {} expected {}", o.tank_energy, expected);
        }
    }
}

/// The speed governor (`Controller::set_speed_limit`), against two oracles: the bound itself
/// on every period, and the path length, which no movement held to `limit` covers faster than
/// `length / limit`.
#[test]
fn the_speed_governor_bounds_the_reference_for_a_lead_and_for_a_fast_demonstration() {
    let m = model(13.7);
    let peak = |out: &[ControlOutput]| out.iter().map(|o| o.v_d.norm()).fold(0.0, f64::max);
    let free = {
        let mut c = Controller::new(m.clone(), ValidParams::default()).unwrap();
        run_with(&mut c, 14_000, |r| (r.y, r.y_dot))
    };
    let v0 = peak(&free);
    let length: f64 = free.windows(2).map(|w| (w[1].p_d - w[0].p_d).norm()).sum();
    let ahead = |r: &control::Reference| {
        let dir = r.y_dot / r.y_dot.norm().max(1e-12);
        (r.y + dir * 0.02, r.y_dot)
    };
    for law in [TimingLaw::Robust, TimingLaw::Synchronized] {
        let params = ValidParams::new(params_with(law)).unwrap();
        // A person 2 cm ahead along the path the whole way: tau falls, the reference speeds
        // up past 1.2 times its demonstrated peak unless governed.
        let limit = 1.2 * v0;
        let mut led = Controller::new(m.clone(), params).unwrap();
        let mut governed = led.clone();
        governed.set_speed_limit(limit);
        let led = run_with(&mut led, 8000, ahead);
        let governed_out = run_with(&mut governed, 8000, ahead);
        assert!(
            peak(&led) > 1.5 * limit,
            "{law:?}: led to {} only",
            peak(&led)
        );
        assert!(
            peak(&governed_out) <= limit * 1.001,
            "{law:?}: {} against {limit}",
            peak(&governed_out)
        );
        assert_eq!(governed.speed_limit(), limit);
        // A movement demonstrated at twice the limit's speed runs at the limit, and takes at
        // least its length over the limit.
        let limit = 0.5 * v0;
        let mut c = Controller::new(m.clone(), params).unwrap();
        c.set_speed_limit(limit);
        let out = run_with(&mut c, 60_000, |r| (r.y, r.y_dot));
        let end = out.iter().position(|o| o.finished).expect("it finishes");
        assert!(peak(&out) <= limit * 1.001, "{law:?}: {}", peak(&out));
        let took = end as f64 * DT;
        assert!(
            took >= length / limit && took > 13.7,
            "{law:?}: {took} s for {length} m at {limit} m/s"
        );
        // Kept across a reset and a change of the parameters.
        c.reset();
        c.set_params(params).unwrap();
        assert_eq!(c.speed_limit(), limit);
    }
}
