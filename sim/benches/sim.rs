//! One control period of the simulated LWR4+: measurement, controller, KUKA layer and
//! dynamics. The `repair` scenario's speed-up over real time is 1 ms / this.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use std::hint::black_box;

use control::{ControlInput, Controller, TrainOptions, ValidParams, Vec3, train};
use criterion::{Criterion, criterion_group, criterion_main};
use sim::scenario::reference_demonstration;
use sim::{ArmParams, Plant, SimulatedArm, home, isir, limits_set_a};

fn sim_step_lwr4(c: &mut Criterion) {
    let model = train(&reference_demonstration(13.7), &TrainOptions::default()).unwrap();
    let fresh = || {
        (
            Controller::new(model.clone(), ValidParams::default()).unwrap(),
            SimulatedArm::new(isir(), limits_set_a(), ArmParams::default(), home()),
        )
    };
    let (mut ctl, mut arm) = fresh();
    let mut i = 0u64;
    c.bench_function("sim_step_lwr4", |b| {
        b.iter(|| {
            i += 1;
            if i.is_multiple_of(10_000) {
                (ctl, arm) = fresh();
            }
            let f_h = Vec3::new(0.0, if i % 5000 > 2500 { 15.0 } else { 0.0 }, 0.0);
            let s = arm.sense(&f_h, &Vec3::zeros());
            let out = ctl.step(&ControlInput {
                p: s.p,
                v: s.v,
                f_ext: s.f_ext_hat,
                dt: 1e-3,
                model: Some(s.model),
                pose: s.pose,
            });
            arm.advance(&out.f_c, out.pose.as_ref(), &f_h, &Vec3::zeros(), 1e-3);
            black_box(out.k)
        })
    });
}

/// The whole `repair` scenario on the LWR4+ (23 s of simulated time, training included).
fn scenario_repair(c: &mut Criterion) {
    let config = sim::scenario::ScenarioConfig::default();
    let mut group = c.benchmark_group("scenario");
    group.sample_size(20);
    group.bench_function("repair_lwr4", |b| {
        b.iter(|| {
            black_box(sim::scenario::run(
                sim::scenario::ScenarioName::Repair,
                &config,
            ))
        })
    });
    group.finish();
}

/// One point of `phri sim sweep` on the LWR4+: the faster user (1.5x) with the default law,
/// about 12 s simulated, with the model the sweep learns once for all its points. Real-time
/// factor per core = the simulated time / this.
fn sweep_point_lwr4(c: &mut Criterion) {
    let point = sim::study::SweepPoint {
        law: control::TimingLaw::Robust,
        friction: 0.05,
        n_y: 1e5,
        user_ratio: Some(1.5),
    };
    let model = sim::study::sweep_model();
    let simulated = sim::study::sweep_point_with(&model, point).simulated_s;
    eprintln!("sweep point: {simulated} s simulated");
    let mut group = c.benchmark_group("sweep");
    group.sample_size(20);
    group.bench_function("point_lwr4", |b| {
        b.iter(|| black_box(sim::study::sweep_point_with(&model, point)))
    });
    // What the sweep no longer repeats per point: learning the reference demonstration.
    group.bench_function("learn_once", |b| {
        b.iter(|| black_box(sim::study::sweep_model()))
    });
    group.finish();
}

criterion_group!(benches, sim_step_lwr4, scenario_repair, sweep_point_lwr4);
criterion_main!(benches);
