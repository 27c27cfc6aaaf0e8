//! Hot paths of the control crate: one controller period and DMP learning.
#![allow(missing_docs)] // criterion_group! generates undocumented items

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use control::{ControlInput, Controller, TrainOptions, ValidParams, Vec3, train};
use criterion::{Criterion, criterion_group, criterion_main};

/// One full `Controller::step` with N = 110 kernels, mid-movement, with a user pushing.
fn control_tick(c: &mut Criterion) {
    let demo = common::demonstration(13.7, 1000.0, 0.0);
    let model = train(&demo, &TrainOptions::default()).unwrap();
    let mut ctl = Controller::new(model, ValidParams::default()).unwrap();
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
            };
            black_box(ctl.step(black_box(&input)))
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

criterion_group!(benches, control_tick, dmp_train);
criterion_main!(benches);
