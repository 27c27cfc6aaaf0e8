//! The simulated LWR4+ with the KUKA layer: stable at the paper's stiffness, orientation
//! held, realistic force sensing, limits reported.

use nalgebra::Vector3;
use sim::{ArmParams, JointVector, SimulatedArm, isir, limits_set_a};

fn q0() -> JointVector {
    JointVector::from([0.0, 0.6, 0.0, -1.4, 0.0, 0.7, 0.0])
}

fn arm(params: ArmParams) -> SimulatedArm {
    SimulatedArm::new(isir(), limits_set_a(), params, q0())
}

/// Runs a Cartesian spring-damper `F = -k (p - target) - d v` for `steps` periods.
fn hold(
    a: &mut SimulatedArm,
    target: Vector3<f64>,
    k: f64,
    d: f64,
    steps: usize,
    f_h: Vector3<f64>,
) -> f64 {
    let mut worst: f64 = 0.0;
    for _ in 0..steps {
        let m = a.measure(&f_h);
        let f_c = -(m.p - target) * k - m.v * d;
        a.step(&f_c, &f_h, 1e-3);
        worst = worst.max((a.position() - target).norm());
        assert!(a.q().iter().all(|x| x.is_finite()), "integration blew up");
    }
    worst
}

#[test]
fn holds_its_pose_against_residual_friction_at_the_paper_stiffness() {
    let mut a = arm(ArmParams::default());
    let p0 = a.position();
    let worst = hold(&mut a, p0, 2010.0, 25.0, 3000, Vector3::zeros());
    assert!(worst < 1e-3, "drifted {worst} m");
    assert!(a.qd().norm() < 1e-2);
}

#[test]
fn a_step_of_the_set_point_settles_without_instability() {
    let mut a = arm(ArmParams::default());
    let target = a.position() + Vector3::new(0.02, -0.01, 0.01);
    hold(&mut a, target, 2010.0, 25.0, 4000, Vector3::zeros());
    assert!(
        (a.position() - target).norm() < 2e-3,
        "{}",
        (a.position() - target).norm()
    );
    // The orientation is held by the rotational spring.
    let r0 = isir().flange(&q0()).rotation;
    let r = isir().flange(a.q()).rotation;
    let angle = nalgebra::Rotation3::from_matrix_unchecked(r * r0.transpose()).angle();
    assert!(angle < 0.02, "orientation drifted {angle} rad");
}

#[test]
fn a_human_push_displaces_a_soft_arm_by_f_over_k() {
    let mut a = arm(ArmParams {
        friction_fraction: 0.0,
        ..ArmParams::default()
    });
    let p0 = a.position();
    hold(&mut a, p0, 200.0, 25.0, 4000, Vector3::new(0.0, 10.0, 0.0));
    let d = a.position() - p0;
    assert!((d.y - 0.05).abs() < 3e-3 && d.x.abs() < 3e-3, "{d}");
}

#[test]
fn force_estimate_has_the_configured_bias_and_noise_and_is_flagged_at_singularities() {
    let mut a = arm(ArmParams::default());
    let f_h = Vector3::new(5.0, 0.0, -3.0);
    let n = 5000;
    let samples: Vec<Vector3<f64>> = (0..n).map(|_| a.measure(&f_h).f_ext_hat).collect();
    let mean = samples.iter().sum::<Vector3<f64>>() / n as f64;
    let expected = f_h + Vector3::new(1.0, -1.5, 0.8);
    assert!((mean - expected).norm() < 0.1, "mean {mean}");
    let var = samples.iter().map(|s| (s - mean).x.powi(2)).sum::<f64>() / n as f64;
    assert!((var.sqrt() - 1.5).abs() < 0.1, "std {}", var.sqrt());
    assert!(a.measure(&f_h).f_ext_reliable);

    // Candle pose: no joint moves the flange vertically, the estimate is unreliable.
    let mut candle = SimulatedArm::new(
        isir(),
        limits_set_a(),
        ArmParams::default(),
        JointVector::zeros(),
    );
    let m = candle.measure(&f_h);
    assert!(!m.f_ext_reliable);
    assert_eq!(m.f_ext_hat, Vector3::zeros());
}

#[test]
fn limits_are_reported() {
    let mut q = q0();
    q[1] = 2.2; // beyond 120 degrees
    let mut a = SimulatedArm::new(isir(), limits_set_a(), ArmParams::default(), q);
    assert!(a.measure(&Vector3::zeros()).position_limit);
    // A huge commanded force saturates the joint torques.
    let mut a = arm(ArmParams::default());
    a.step(&Vector3::new(5000.0, 0.0, 0.0), &Vector3::zeros(), 1e-3);
    assert!(a.measure(&Vector3::zeros()).torque_saturated);
}

#[test]
fn kuka_joint_and_cartesian_impedance_commands_hold_the_arm() {
    use sim::ArmCommand;
    let mut a = arm(ArmParams::default());
    let q0 = *a.q();
    let p0 = a.position();
    // KUKA's joint impedance hold, as in monitor mode.
    for _ in 0..2000 {
        a.step_command(
            &ArmCommand::JointImpedance {
                q_d: q0.into(),
                stiffness: [2000.0, 2000.0, 1000.0, 1000.0, 300.0, 100.0, 50.0],
                damping: [0.7; 7],
                torque: [0.0; 7],
            },
            &Vector3::new(0.0, 5.0, 0.0),
            1e-3,
        );
    }
    assert!(
        (a.q() - q0).norm() < 0.01,
        "joint hold drifted {}",
        (a.q() - q0).norm()
    );
    // Cartesian impedance to a pose 1 cm away.
    let rotation = isir().flange(&q0).rotation;
    let target = p0 + Vector3::new(0.01, 0.0, 0.0);
    for _ in 0..3000 {
        a.step_command(
            &ArmCommand::CartesianImpedance {
                rotation,
                translation: target.into(),
                stiffness: [2000.0, 2000.0, 2000.0, 50.0, 50.0, 50.0],
                damping: [0.7; 6],
                force: [0.0; 3],
                moment: [0.0; 3],
            },
            &Vector3::zeros(),
            1e-3,
        );
        assert!(a.q().iter().all(|x| x.is_finite()));
    }
    assert!(
        (a.position() - target).norm() < 2e-3,
        "{}",
        (a.position() - target).norm()
    );
}

/// The measured angular velocity is the flange's: over every 50 ms its samples add up
/// (trapezoid) to the flange's own turn within 0.01 degree and 10 %, with residual friction on every joint and a moment on the wrist.
/// (The wrist's roll joint is light, 7e-5 kg m^2: its smoothed Coulomb friction, taken
/// explicitly, once chattered at the sub-step rate at 0.4 rad/s, which the flange's
/// orientation did not show and its sampled angular velocity did.)
#[test]
fn the_angular_velocity_is_the_rate_of_the_orientation() {
    let mut a = arm(ArmParams {
        friction_fraction: 0.1,
        ..ArmParams::default()
    });
    let target = a.position() + Vector3::new(0.05, -0.03, 0.02);
    let (mut start, mut sum) = (a.measure(&Vector3::zeros()).rotation, Vector3::zeros());
    let mut worst: f64 = 0.0;
    for i in 1..=1000 {
        let m = a.measure(&Vector3::zeros());
        let f_c = -(m.p - target) * 800.0 - m.v * 60.0;
        let m_h = Vector3::new(0.0, 0.1, if i < 500 { 0.4 } else { 0.0 });
        a.step_wrench(
            &sim::ArmCommand::Cartesian(f_c),
            &Vector3::zeros(),
            &m_h,
            1e-3,
        );
        // The trapezoid of the period's two samples.
        sum += (m.w + a.angular_velocity()) * 0.5e-3;
        if i % 50 == 0 {
            let now = a.measure(&Vector3::zeros()).rotation;
            let turn = control::rotation_error(&now, &start);
            worst = worst.max((turn - sum).norm() / (2e-4 + 0.1 * turn.norm()));
            (start, sum) = (now, Vector3::zeros());
        }
    }
    assert!(
        worst < 1.0,
        "the sampled angular velocity left the orientation's turn by {worst}"
    );
}
