//! Hot paths of the FRI link: decode one measurement and encode one command; torque mode's
//! joint torques for one period.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fri::convert::{Joints, jacobian_to_kuka, mass_matrix_to_kuka};
use fri::drive::{TaskModel, wrench_setpoint};
use fri::{CMD_SIZE, Command, MSR_SIZE, Measurement};
use nalgebra::{SMatrix, Vector3};

fn fri_decode_encode(c: &mut Criterion) {
    let mut m = Measurement::default();
    for (i, v) in m.jacobian.iter_mut().enumerate() {
        *v = i as f32 * 0.01;
    }
    let mut msr = [0u8; MSR_SIZE];
    m.encode(&mut msr);
    let mut out = [0u8; CMD_SIZE];
    c.bench_function("fri_decode_encode", |b| {
        b.iter(|| {
            let m = Measurement::decode(black_box(&msr)).unwrap();
            let mut cmd = Command::default();
            cmd.header.refl_seq = m.header.send_seq;
            cmd.jnt_pos = m.cmd_jnt_pos;
            cmd.encode(&mut out);
            black_box(out[0])
        })
    });
}

/// Torque mode during a cycle with a remote operator pushing, as the link runs it each period:
/// the measurement's task model (a 7x7 Cholesky, `G = J M^-1 J^T`), the state's Cartesian
/// inertia (a 3x3 inverse), the hand's moment for the operator's force (a 3x3 solve) and
/// `J^T [F_c; m]` with the null-space damping (a 6x6 inverse), from a measurement with a full
/// mass matrix.
fn fri_torque_command(c: &mut Criterion) {
    let mut m = Measurement::default();
    let j = SMatrix::<f64, 6, 7>::from_fn(|r, c| ((r * 7 + c) as f64 * 0.37).sin());
    let a = SMatrix::<f64, 7, 7>::from_fn(|r, c| ((r * 7 + c) as f64 * 0.53).cos());
    let mass = a * a.transpose() + SMatrix::<f64, 7, 7>::identity() * 0.1;
    m.jacobian = jacobian_to_kuka(&j);
    m.mass_matrix = mass_matrix_to_kuka(&mass);
    let qd = Joints::from([0.1, -0.2, 0.05, 0.3, -0.1, 0.2, 0.0]);
    let f_c = Vector3::new(3.0, -1.0, 2.0);
    let f_op = Vector3::new(40.0, 0.0, 0.0);
    let m_c = Vector3::new(0.1, 0.2, -0.1);
    c.bench_function("fri_torque_command", |b| {
        b.iter(|| {
            let m = black_box(&m);
            let task = TaskModel::new(m);
            black_box(task.translational_inertia());
            let moment = black_box(m_c) + task.hand_moment(black_box(&f_op));
            black_box(wrench_setpoint(m, &(f_c + f_op), &moment, &qd, 0.5))
        })
    });
}

criterion_group!(benches, fri_decode_encode, fri_torque_command);
criterion_main!(benches);
