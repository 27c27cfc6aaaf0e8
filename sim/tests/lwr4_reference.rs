//! The LWR4+ model against the reference vectors of shared/specs/lwr4.md (sections 1.4
//! and 2.7, computed there with Pinocchio) and model-free invariants.

use nalgebra::Matrix3;
use proptest::prelude::*;
use sim::{JointVector, centro_epiaggio_kinematics, isir};

fn q_t() -> JointVector {
    JointVector::from([0.5, 0.6, -0.4, -1.2, 0.3, 0.8, -0.2])
}
fn v_t() -> JointVector {
    JointVector::from([0.1, -0.2, 0.3, 0.1, -0.1, 0.2, 0.3])
}

fn assert_close(actual: &[f64], expected: &[f64], tol: f64, what: &str) {
    assert_eq!(actual.len(), expected.len());
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        assert!((a - e).abs() <= tol, "{what}[{i}]: {a} vs {e}");
    }
}

#[test]
fn forward_kinematics_matches_section_1_4() {
    let arm = centro_epiaggio_kinematics();
    let candle = arm.flange(&JointVector::zeros());
    assert_close(
        candle.translation.as_slice(),
        &[0.0, 0.0, 1.1785],
        1e-12,
        "candle",
    );
    assert!((candle.rotation - Matrix3::identity()).norm() < 1e-12);

    let mut q = JointVector::zeros();
    q[1] = std::f64::consts::FRAC_PI_2;
    assert_close(
        arm.flange(&q).translation.as_slice(),
        &[-0.868, 0.0, 0.3105],
        1e-12,
        "A2 = 90 deg",
    );

    let f = arm.flange(&q_t());
    assert_close(
        f.translation.as_slice(),
        &[-0.620811, -0.164138, 0.503309],
        1e-6,
        "q_t position",
    );
    let r = Matrix3::new(
        -0.796041, -0.270895, -0.541235, -0.245851, 0.961872, -0.119834, 0.553061, 0.037670,
        -0.832289,
    );
    assert!(
        (f.rotation - r).abs().max() < 1e-6,
        "rotation {}",
        f.rotation
    );
    // The ISIR layout puts the flange at the same place at q_t (spec 2.7).
    let isir_f = isir().flange(&q_t());
    assert_close(
        isir_f.translation.as_slice(),
        &[-0.620811334, -0.164137651, 0.503308748],
        1e-9,
        "ISIR q_t",
    );
}

#[test]
fn dynamics_match_section_2_7() {
    let arm = isir();
    let g = arm.gravity_torques(&q_t());
    assert_close(
        g.as_slice(),
        &[
            0.0,
            -28.031274889,
            -2.738545916,
            11.637018851,
            -0.253647480,
            -0.012695768,
            0.0,
        ],
        1e-8,
        "g(q_t)",
    );
    let cv = arm.coriolis_torques(&q_t(), &v_t());
    assert_close(
        cv.as_slice(),
        &[
            -0.034642940,
            -0.118842291,
            -0.030036768,
            0.002601425,
            -0.000400482,
            0.000002902,
            -0.000004584,
        ],
        1e-8,
        "C v",
    );
    let tau = arm.inverse_dynamics(&q_t(), &v_t(), &JointVector::repeat(0.1));
    assert_close(
        tau.as_slice(),
        &[
            0.180319365,
            -27.978585559,
            -2.645368992,
            11.638949271,
            -0.252541091,
            -0.012230735,
            -0.000003800,
        ],
        1e-8,
        "RNEA",
    );
    let mut q = JointVector::zeros();
    q[1] = std::f64::consts::FRAC_PI_2;
    assert_close(
        arm.gravity_torques(&q).as_slice(),
        &[
            0.0,
            -42.441763325,
            -0.472715471,
            12.176027313,
            -0.260083779,
            -0.023103346,
            0.0,
        ],
        1e-8,
        "g at A2 = 90 deg",
    );

    let m = arm.mass_matrix(&q_t());
    let expected = [
        [
            1.277817017,
            0.135138823,
            0.604821570,
            0.130693705,
            0.000758499,
            0.000451777,
            -0.000058343,
        ],
        [
            0.135138823,
            1.843669379,
            0.260183037,
            -0.532748994,
            0.005596403,
            0.003488382,
            -0.000010818,
        ],
        [
            0.604821570,
            0.260183037,
            0.365274626,
            -0.003785358,
            0.004554734,
            0.001115392,
            -0.000027079,
        ],
        [
            0.130693705,
            -0.532748994,
            -0.003785358,
            0.406709795,
            -0.003625366,
            -0.003938974,
            -0.000014861,
        ],
        [
            0.000758499,
            0.005596403,
            0.004554734,
            -0.003625366,
            0.007704034,
            0.000031569,
            0.000048839,
        ],
        [
            0.000451777,
            0.003488382,
            0.001115392,
            -0.003938974,
            0.000031569,
            0.003473162,
            0.000000000,
        ],
        [
            -0.000058343,
            -0.000010818,
            -0.000027079,
            -0.000014861,
            0.000048839,
            0.000000000,
            0.000070100,
        ],
    ];
    for (i, row) in expected.iter().enumerate() {
        let actual: Vec<f64> = (0..7).map(|j| m[(i, j)]).collect();
        assert_close(&actual, row, 1e-8, &format!("M row {i}"));
    }

    let j = arm.jacobian(&q_t());
    let expected = [
        [
            0.164137651,
            -0.169205595,
            0.083274546,
            -0.119879603,
            0.006006404,
            0.065051316,
            0.0,
        ],
        [
            -0.620811334,
            -0.092437438,
            -0.416837038,
            -0.114829657,
            -0.055480478,
            0.003888742,
            0.0,
        ],
        [
            0.0,
            -0.623504983,
            -0.086722572,
            0.415621516,
            0.004082233,
            -0.042862618,
            0.0,
        ],
        [
            0.0,
            0.479425539,
            -0.495520388,
            -0.159524402,
            -0.975350860,
            0.107345815,
            -0.541235167,
        ],
        [
            0.0,
            -0.877582562,
            -0.270704022,
            0.962394831,
            -0.119253732,
            -0.991541283,
            -0.119834451,
        ],
        [
            1.0,
            0.0,
            0.825335615,
            0.219882136,
            -0.185658954,
            0.072957242,
            -0.832288531,
        ],
    ];
    for (i, row) in expected.iter().enumerate() {
        let actual: Vec<f64> = (0..7).map(|c| j[(i, c)]).collect();
        assert_close(&actual, row, 1e-8, &format!("J row {i}"));
    }
}

fn arb_q() -> impl Strategy<Value = JointVector> {
    prop::array::uniform7(-2.0..2.0f64).prop_map(JointVector::from)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite_and_agrees_with_rnea(q in arb_q()) {
        let arm = isir();
        let m = arm.mass_matrix(&q);
        prop_assert!((m - m.transpose()).abs().max() < 1e-12);
        prop_assert!(m.cholesky().is_some());
        // Column j of M is RNEA with a unit acceleration on j, minus gravity.
        let g = arm.gravity_torques(&q);
        for j in 0..7 {
            let mut e = JointVector::zeros();
            e[j] = 1.0;
            let col = arm.inverse_dynamics(&q, &JointVector::zeros(), &e) - g;
            prop_assert!((col - m.column(j)).abs().max() < 1e-10);
        }
    }

    #[test]
    fn rnea_at_rest_is_gravity_and_forward_dynamics_inverts_it(q in arb_q(), v in arb_q(), a in arb_q()) {
        let arm = isir();
        // At rest the torque that holds the arm is the gradient of its potential energy
        // U(q) = -sum m_i g^T c_i(q) (c_i: each link's centre of mass in the base frame),
        // here by central differences of U, not through the recursion.
        let potential = |q: &JointVector| -> f64 {
            let poses = arm.link_poses(q);
            (0..7)
                .map(|i| {
                    let c = poses[i].rotation * arm.links[i].com + poses[i].translation;
                    -arm.links[i].mass * arm.gravity.dot(&c)
                })
                .sum()
        };
        let at_rest = arm.inverse_dynamics(&q, &JointVector::zeros(), &JointVector::zeros());
        for j in 0..7 {
            let h = 1e-6;
            let (mut up, mut down) = (q, q);
            up[j] += h;
            down[j] -= h;
            let gradient = (potential(&up) - potential(&down)) / (2.0 * h);
            prop_assert!(
                (at_rest[j] - gradient).abs() < 1e-6 * (1.0 + gradient.abs()),
                "joint {}: {} vs dU/dq {}", j, at_rest[j], gradient
            );
        }
        let tau = arm.inverse_dynamics(&q, &v, &a);
        let back = arm.forward_dynamics(&q, &v, &tau).unwrap();
        prop_assert!((back - a).abs().max() < 1e-7, "{back} vs {a}");
    }

    /// v^T (M_dot - 2 C) v = 0: the quadratic form of the skew-symmetric matrix vanishes
    /// (M_dot by central differences along v).
    #[test]
    fn m_dot_minus_2c_is_skew_along_the_motion(q in arb_q(), v in arb_q()) {
        let arm = isir();
        let h = 1e-6;
        let m_dot = (arm.mass_matrix(&(q + v * h)) - arm.mass_matrix(&(q - v * h))) / (2.0 * h);
        let cv = arm.coriolis_torques(&q, &v);
        let form = v.dot(&(m_dot * v)) - 2.0 * v.dot(&cv);
        prop_assert!(form.abs() < 1e-6 * (1.0 + v.norm_squared()), "{form}");
    }

    /// d/dt (kinetic + potential) = qd^T tau: with tau = 0 the power vanishes.
    #[test]
    fn unforced_power_balance(q in arb_q(), v in arb_q()) {
        let arm = isir();
        let a = arm.forward_dynamics(&q, &v, &JointVector::zeros()).unwrap();
        let h = 1e-6;
        let e_plus = arm.energy(&(q + v * h), &(v + a * h));
        let e_minus = arm.energy(&(q - v * h), &(v - a * h));
        let power = (e_plus - e_minus) / (2.0 * h);
        prop_assert!(power.abs() < 1e-5 * (1.0 + v.norm_squared()), "{power}");
    }
}

#[test]
fn energy_is_conserved_by_a_fine_integration_of_the_free_arm() {
    let arm = isir();
    let (mut q, mut v) = (q_t(), v_t());
    let e0 = arm.energy(&q, &v);
    let dt = 1e-4;
    for _ in 0..5000 {
        // Classical RK4 on (q, v).
        let f = |q: &JointVector, v: &JointVector| {
            arm.forward_dynamics(q, v, &JointVector::zeros()).unwrap()
        };
        let k1v = f(&q, &v);
        let k1q = v;
        let k2v = f(&(q + k1q * (dt / 2.0)), &(v + k1v * (dt / 2.0)));
        let k2q = v + k1v * (dt / 2.0);
        let k3v = f(&(q + k2q * (dt / 2.0)), &(v + k2v * (dt / 2.0)));
        let k3q = v + k2v * (dt / 2.0);
        let k4v = f(&(q + k3q * dt), &(v + k3v * dt));
        let k4q = v + k3v * dt;
        q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (dt / 6.0);
        v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
    }
    let e1 = arm.energy(&q, &v);
    assert!(
        (e1 - e0).abs() < 1e-6,
        "energy drifted by {} J over 0.5 s of free fall",
        e1 - e0
    );
}
