//! Hot paths of the control crate: one controller period (position alone, and the whole
//! pose), one DMP step with and without orientation, and DMP learning.
#![allow(missing_docs)] // criterion_group! generates undocumented items

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use control::{
    ControlInput, Controller, Demonstration, Dmp, PoseInput, TrainOptions, ValidParams, Vec3, train,
};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::UnitQuaternion;

/// The speed governor's limit the bridge sets on the simulated LWR4+ (m/s).
const GOVERNED_SPEED: f64 = 0.225;

/// One full `Controller::step` with N = 110 kernels, mid-movement, with a user pushing.
fn control_tick(c: &mut Criterion) {
    let demo = common::demonstration(13.7, 1000.0, 0.0);
    let model = train(&demo, &TrainOptions::default()).unwrap();
    let mut ctl = Controller::new(model, ValidParams::default()).unwrap();
    // Governed, as the bridge runs it (90 % of the LWR4+'s 0.25 m/s reference limit).
    ctl.set_speed_limit(GOVERNED_SPEED);
    let mut i = 0u64;
    c.bench_function("control_tick", |b| {
        b.iter(|| {
            i += 1;
            if ctl.phase() < 0.06 {
                ctl.reset();
            }
            let r = ctl.reference();
            let wobble = (i % 97) as f64 * 1e-5;
            let input = ControlInput {
                p: r.y + Vec3::new(wobble, -wobble, 0.5 * wobble),
                v: r.y_dot,
                f_ext: Vec3::new(0.0, 3.0 + wobble, 1.0),
                dt: 1e-3,
                model: None,
                pose: None,
            };
            black_box(ctl.step(black_box(&input)))
        })
    });
}

/// The same period over the whole pose: a model with orientation, the robot reporting its
/// orientation, angular velocity and a moment (issue 17, item 6: under 600 ns).
fn control_tick_pose(c: &mut Criterion) {
    let demo = with_orientation(&common::demonstration(13.7, 1000.0, 0.0));
    let model = train(&demo, &TrainOptions::default()).unwrap();
    let mut ctl = Controller::new(model, ValidParams::default()).unwrap();
    // Governed, as the bridge runs it (90 % of the LWR4+'s 0.25 m/s reference limit).
    ctl.set_speed_limit(GOVERNED_SPEED);
    // The measured orientation is the last period's reference tilted by a small wobble,
    // whose 97 rotations are made once: the loop times the controller, not the test input.
    let tilts: Vec<UnitQuaternion<f64>> = (0..97)
        .map(|i| {
            let w = i as f64 * 1e-5;
            UnitQuaternion::from_scaled_axis(Vec3::new(w, 0.0, -w))
        })
        .collect();
    let mut q_d = ctl.orientation_reference().unwrap();
    let mut i = 0u64;
    c.bench_function("control_tick_pose", |b| {
        b.iter(|| {
            i += 1;
            if ctl.phase() < 0.06 {
                ctl.reset();
            }
            let r = ctl.reference();
            let k = (i % 97) as usize;
            let wobble = k as f64 * 1e-5;
            let input = ControlInput {
                p: r.y + Vec3::new(wobble, -wobble, 0.5 * wobble),
                v: r.y_dot,
                f_ext: Vec3::new(0.0, 3.0 + wobble, 1.0),
                dt: 1e-3,
                model: None,
                pose: Some(PoseInput {
                    q: tilts[k] * q_d,
                    w: Vec3::new(0.0, wobble, 0.01),
                    m_ext: Vec3::new(0.2, 0.0, 0.6 + wobble),
                }),
            };
            let out = ctl.step(black_box(&input));
            if let Some(p) = &out.pose {
                q_d = p.q_d;
            }
            black_box(out)
        })
    });
}

/// Learning a 13.7 s demonstration sampled at 1 kHz with N = 110.
fn dmp_train(c: &mut Criterion) {
    let demo = common::demonstration(13.7, 1000.0, 2e-4);
    let opts = TrainOptions::default();
    c.bench_function("dmp_train_13700x110", |b| {
        b.iter(|| black_box(train(black_box(&demo), &opts).unwrap()))
    });
}

/// The reference demonstration with an orientation: 40 degrees about a tilted axis by the
/// path's own timing.
fn with_orientation(demo: &Demonstration) -> Demonstration {
    let axis = Vec3::new(0.3, -0.4, 0.85).normalize();
    let span = demo.duration();
    let q = demo
        .times()
        .iter()
        .map(|t| {
            let s = t / span;
            let q = control::quat_exp(&(axis * (40f64.to_radians() * common::min_jerk(s))));
            [q.w, q.i, q.j, q.k]
        })
        .collect();
    let p = demo.positions().iter().map(|p| [p.x, p.y, p.z]).collect();
    Demonstration::with_orientation(demo.times().to_vec(), p, q).unwrap()
}

/// One `Dmp::advance`, N = 110, position only and with orientation (the same phase, a
/// second transformation system and its two kernel mixtures).
fn dmp_advance(c: &mut Criterion) {
    let demo = common::demonstration(13.7, 1000.0, 0.0);
    let opts = TrainOptions::default();
    for (name, demo) in [
        ("dmp_advance", demo.clone()),
        ("dmp_advance_pose", with_orientation(&demo)),
    ] {
        let mut dmp = Dmp::new(train(&demo, &opts).unwrap());
        c.bench_function(name, |b| {
            b.iter(|| {
                if dmp.phase() < 0.06 {
                    dmp.reset();
                }
                dmp.advance(black_box(13.7), 1.0, 1e-3);
                black_box(dmp.orientation())
            })
        });
    }
}

/// Learning the 13.7 s demonstration at 1 kHz with orientation.
fn dmp_train_pose(c: &mut Criterion) {
    let demo = with_orientation(&common::demonstration(13.7, 1000.0, 2e-4));
    let opts = TrainOptions::default();
    c.bench_function("dmp_train_pose_13700x110", |b| {
        b.iter(|| black_box(train(black_box(&demo), &opts).unwrap()))
    });
}

criterion_group!(
    benches,
    control_tick,
    control_tick_pose,
    dmp_train,
    dmp_advance,
    dmp_train_pose
);
criterion_main!(benches);
