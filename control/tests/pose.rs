//! The controller over the whole pose (issue 17, items 2 and 3): the rotational impedance
//! of (10), the rotational variable stiffness of (12)-(15), one tank for both, and the
//! duration law over `[p~; w_r e_r]`.
//!
//! The oracles are independent of the controller's own arithmetic: nalgebra's quaternion
//! algebra for the orientation error, and the closed forms of the laws.

mod common;

use common::{min_jerk, path};
use control::{
    ControlInput, ControlOutput, Controller, ControllerParams, Demonstration, DmpModel, PoseInput,
    StepStatus, TrainOptions, ValidParams, Vec3, train,
};
use nalgebra::{Quaternion, UnitQuaternion};

const DT: f64 = 1e-3;

/// A 3 s movement; with `turn`, the tool also turns by 60 degrees about z on the same
/// minimum-jerk profile.
fn model(turn: bool) -> DmpModel {
    let n = 3001;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-3).collect();
    let p: Vec<[f64; 3]> = t.iter().map(|&t| path(t, 3.0).into()).collect();
    let demo = if turn {
        let q = t
            .iter()
            .map(|&t| {
                let r = orientation(t);
                [r.w, r.i, r.j, r.k]
            })
            .collect();
        Demonstration::with_orientation(t, p, q).unwrap()
    } else {
        Demonstration::new(t, p).unwrap()
    };
    train(&demo, &TrainOptions::default()).unwrap()
}

fn start() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(3.0, 0.2, -0.4)
}

fn orientation(t: f64) -> UnitQuaternion<f64> {
    let s = (t / 3.0).clamp(0.0, 1.0);
    UnitQuaternion::from_scaled_axis(Vec3::z() * (60f64.to_radians() * min_jerk(s))) * start()
}

/// A period of a robot that tracks the position reference exactly and reports `pose`.
fn tracking(c: &Controller, pose: PoseInput) -> ControlInput {
    let r = c.reference();
    ControlInput {
        p: r.y,
        v: r.y_dot,
        f_ext: Vec3::zeros(),
        dt: DT,
        model: None,
        pose: Some(pose),
    }
}

fn still(q: UnitQuaternion<f64>, m_ext: Vec3) -> PoseInput {
    PoseInput {
        q,
        w: Vec3::zeros(),
        m_ext,
    }
}

/// The orientation error by nalgebra's own algebra: the scaled axis of `q q_d^-1`.
fn error_oracle(q: &UnitQuaternion<f64>, q_d: &UnitQuaternion<f64>) -> Vec3 {
    (q * q_d.inverse()).scaled_axis()
}

fn pose(out: &ControlOutput) -> control::PoseOutput {
    out.pose.expect("a pose input gives a pose output")
}

#[test]
fn a_position_only_model_holds_the_first_orientation_with_the_rotational_impedance() {
    let params = ValidParams::default();
    let r = params.rotation;
    let mut c = Controller::new(model(false), params).unwrap();
    let held = start();
    assert_eq!(c.orientation_reference(), None);
    let first = c.step(&tracking(&c, still(held, Vec3::zeros())));
    assert_eq!(pose(&first).q_d, held);
    assert_eq!(c.orientation_reference(), Some(held));
    // Tilted by 0.1 rad about an oblique axis and turning: the command is
    // -(k_c + beta k_r) e_r - d omega, with e_r from nalgebra.
    let tilt = UnitQuaternion::from_scaled_axis(Vec3::new(0.06, -0.08, 0.0)) * held;
    let w = Vec3::new(0.0, 0.2, -0.1);
    for _ in 0..50 {
        let k_r = c.k_rotation();
        let out = c.step(&tracking(
            &c,
            PoseInput {
                q: tilt,
                w,
                m_ext: Vec3::zeros(),
            },
        ));
        let p = pose(&out);
        assert_eq!(p.q_d, held, "the held orientation does not follow the arm");
        let e_r = error_oracle(&tilt, &held);
        assert!((p.e_r - e_r).norm() < 1e-12, "{} vs {e_r}", p.e_r);
        assert!((e_r.norm() - 0.1).abs() < 1e-12);
        assert_eq!(p.k, k_r);
        assert_eq!(p.stiffness, r.k_c + out.beta * k_r);
        assert_eq!(p.damping, r.d);
        let expected = -e_r * (r.k_c + out.beta * k_r) - w * r.d;
        assert!((p.m_c - expected).norm() < 1e-12, "{} vs {expected}", p.m_c);
        assert!((p.m_u + e_r * (out.beta * k_r)).norm() < 1e-12);
        // One tank for the pose: its powers include the rotation's.
        assert!((p.power_stiffness - out.beta * k_r * e_r.dot(&w)).abs() < 1e-12);
        assert!((p.power_damping - 0.5 * out.mu * r.d * w.norm_squared()).abs() < 1e-12);
    }
    // A new cycle forgets the held orientation.
    c.reset();
    assert_eq!(c.orientation_reference(), None);
}

#[test]
fn a_twist_lowers_the_rotational_stiffness_and_letting_go_restores_it() {
    let params = ValidParams::default();
    let r = params.rotation;
    let mut c = Controller::new(model(false), params).unwrap();
    let q = start();
    assert_eq!(c.k_rotation(), r.k_init);
    // 3 s of a 3 Nm twist (2.5 Nm past the dead band) while the orientation is held.
    let mut lowest = f64::INFINITY;
    for _ in 0..3000 {
        let out = c.step(&tracking(&c, still(q, Vec3::new(0.0, 0.0, 3.0))));
        lowest = lowest.min(pose(&out).k);
        assert!(out.tank_energy >= 0.0 && out.tank_energy <= params.tank.max);
    }
    // (14) at rest: k settles where (k / k_c) |M| / lambda_2 = 1, 0.7 Nm/rad.
    let settled = r.k_c * r.lambda_2 / (3.0 - r.dead_band);
    assert!(
        (c.k_rotation() - settled).abs() < 0.05 * settled,
        "k_r {} against {settled}",
        c.k_rotation()
    );
    assert!(lowest < 5.0, "lowest k_r {lowest}");
    // The translational stiffness did not see the twist.
    assert!(c.k() > 1900.0, "k {}", c.k());
    // Let go: k_r climbs back to k_max on (14)'s free-motion rate,
    // 2 sqrt(k) = k_f t + const: about 7 s from 0.7 to 50 Nm/rad.
    for _ in 0..10_000 {
        c.step(&tracking(&c, still(q, Vec3::zeros())));
    }
    assert!(c.k_rotation() > 0.99 * r.k_max, "k_r {}", c.k_rotation());
}

/// Runs an orientation model for 3 s while a person holds the tool at its start
/// orientation with a 3 Nm twist against the turn (the position tracks exactly); returns the
/// phase after 1.5 s and after 3 s.
fn held_twist(weight: f64) -> (f64, f64) {
    let mut p = ControllerParams::default();
    p.rotation.weight = weight;
    let mut c = Controller::new(model(true), ValidParams::new(p).unwrap()).unwrap();
    let q = start();
    let mut half = 0.0;
    for i in 0..3000 {
        c.step(&tracking(&c, still(q, Vec3::new(0.0, 0.0, -3.0))));
        if i == 1499 {
            half = c.phase();
        }
    }
    (half, c.phase())
}

#[test]
fn a_person_who_only_twists_the_tool_holds_the_movement() {
    // Unhindered, the phase after 1.5 s of a 3 s movement (a_x = 1: x = exp(-t / tau)).
    let free = {
        let mut c = Controller::new(model(true), ValidParams::default()).unwrap();
        for i in 0..1500 {
            let q = orientation(i as f64 * DT);
            c.step(&tracking(&c, still(q, Vec3::zeros())));
        }
        c.phase()
    };
    let a_x = model(true).params().a_x;
    assert!(
        (free - (-a_x * 0.5f64).exp()).abs() < 0.02,
        "free phase {free}"
    );
    // Held against the turn: the orientation lags its reference along the turn, and with
    // the default weight that lag is the person's, as a held push is. The reference gets
    // ahead until the lag is about a degree (n_y w_r^2 e_r^T z_r = tau_s, xi = 0), then
    // the phase stops: over the next 1.5 s it moves by less than 1 %.
    let (half, end) = held_twist(ControllerParams::default().rotation.weight);
    assert!(half > 0.5, "held phase {half} (free {free})");
    assert!(half - end < 0.01, "the phase crept from {half} to {end}");
    // With weight 0 the duration law sees the position alone, as in the paper: the
    // position tracks, so the movement goes on although the tool is held.
    let (ignored, _) = held_twist(0.0);
    assert!(
        (ignored - free).abs() < 0.02,
        "phase {ignored} (free {free})"
    );
}

#[test]
fn the_orientation_reference_is_the_orientation_dmps() {
    let mut c = Controller::new(model(true), ValidParams::default()).unwrap();
    let mut worst: f64 = 0.0;
    for i in 0..3000 {
        let q = orientation(i as f64 * DT);
        let out = c.step(&tracking(&c, still(q, Vec3::zeros())));
        let p = pose(&out);
        worst = worst.max(error_oracle(&q, &p.q_d).norm());
        assert!((p.e_r - error_oracle(&q, &p.q_d)).norm() < 1e-12);
    }
    // Learned from the profile itself: the reference follows it to a fraction of a degree.
    assert!(worst.to_degrees() < 0.5, "{} deg", worst.to_degrees());
}

#[test]
fn a_malformed_orientation_is_invalid_input_and_commands_damping_only() {
    let params = ValidParams::default();
    let mut c = Controller::new(model(false), params).unwrap();
    c.step(&tracking(&c, still(start(), Vec3::zeros())));
    let (x, k_r) = (c.phase(), c.k_rotation());
    let w = Vec3::new(0.3, 0.0, 0.0);
    let long = UnitQuaternion::new_unchecked(Quaternion::new(1.1, 0.0, 0.0, 0.0));
    for bad in [
        PoseInput {
            q: long,
            w,
            m_ext: Vec3::zeros(),
        },
        PoseInput {
            q: start(),
            w: Vec3::new(f64::NAN, 0.0, 0.0),
            m_ext: Vec3::zeros(),
        },
        PoseInput {
            q: start(),
            w,
            m_ext: Vec3::new(0.0, f64::INFINITY, 0.0),
        },
    ] {
        let out = c.step(&tracking(&c, bad));
        assert_eq!(out.status, StepStatus::InvalidInput);
        let p = pose(&out);
        if bad.w.iter().all(|v| v.is_finite()) {
            assert_eq!(p.m_c, -bad.w * params.rotation.d);
        } else {
            assert_eq!(p.m_c, Vec3::zeros());
        }
        assert_eq!(p.m_u, Vec3::zeros());
        assert_eq!((c.phase(), c.k_rotation()), (x, k_r));
    }
}

#[test]
fn new_gains_keep_the_held_orientation_and_clamp_the_rotational_stiffness() {
    let mut c = Controller::new(model(false), ValidParams::default()).unwrap();
    let q = start();
    for _ in 0..10 {
        c.step(&tracking(&c, still(q, Vec3::zeros())));
    }
    let mut p = ControllerParams::default();
    p.rotation.k_max = 50.0;
    p.rotation.k_init = 50.0;
    c.set_params(ValidParams::new(p).unwrap()).unwrap();
    assert_eq!(c.orientation_reference(), Some(q));
    assert!(c.k_rotation() <= 50.0);
    // Gains JSON without a rotation section read the defaults; an unknown field is named.
    let old: ControllerParams = serde_json::from_str(r#"{"stiffness": {"k_max": 1500}}"#).unwrap();
    assert_eq!(old.rotation, control::RotationParams::default());
    let err = serde_json::from_str::<ValidParams>(r#"{"rotation": {"k_max": 299, "k_c": 5}}"#)
        .unwrap_err()
        .to_string();
    assert!(err.contains("rotation.k_c"), "{err}");
}

/// Holds the tool at its start orientation as [`held_twist`] does, with a twist of
/// `moment` Nm against the turn from 0.2 s (after the touch detector's 0.1 s tare), and
/// `timing.touch_force` = `touch`; returns the phase after 1.5 s, and whether the rotational
/// force conditioning passed any of the moment.
fn lightly_held(moment: f64, touch: f64) -> (f64, bool) {
    let mut p = ControllerParams::default();
    p.timing.touch_force = touch;
    let mut c = Controller::new(model(true), ValidParams::new(p).unwrap()).unwrap();
    let mut conditioned = false;
    for i in 0..1500 {
        let m = if i >= 200 { moment } else { 0.0 };
        let out = c.step(&tracking(&c, still(start(), Vec3::new(0.0, 0.0, m))));
        conditioned |= pose(&out).m_cond != Vec3::zeros();
    }
    (c.phase(), conditioned)
}

#[test]
fn a_twist_lighter_than_the_dead_band_holds_the_movement_as_a_firm_one_does() {
    // 0.3 Nm is under the rotational dead band (0.5 Nm): the stiffness law never feels it,
    // the touch detector on the moment does (timing.touch_force 2 N is 0.2 Nm at lambda_2's
    // ratio, 70 N : 7 Nm). The band then closes for the lag, and the movement stops where the
    // 3 Nm hold of the test above stops it, by a different path (the conditioned moment).
    let (firm, firm_conditioned) = lightly_held(-3.0, 2.0);
    let (light, light_conditioned) = lightly_held(-0.3, 2.0);
    assert!(firm_conditioned && !light_conditioned);
    assert!((light - firm).abs() < 0.01, "light {light}, firm {firm}");
    // Without the detector (touch_force 0) the light twist is not felt: the reference runs
    // ahead until the lag leaves the band, as with nobody there at all.
    let (unfelt, _) = lightly_held(-0.3, 0.0);
    let (nobody, _) = lightly_held(0.0, 2.0);
    println!(
        "phase after 1.5 s: firm {firm:.3}, light {light:.3}, unfelt {unfelt:.3}, nobody {nobody:.3}"
    );
    assert!(firm - unfelt > 0.2, "unfelt {unfelt}, firm {firm}");
    assert!(
        (unfelt - nobody).abs() < 1e-9,
        "unfelt {unfelt}, nobody {nobody}"
    );
}
