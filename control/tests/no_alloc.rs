//! `Controller::step` and the operator's port must not allocate: a counting global allocator
//! proves it.
//!
//! Only allocations made on the thread that runs `step` are counted: the test harness's
//! own threads (its main thread, a loaded CI machine's timeout reporter) may allocate
//! at any time, and did (CI counted 4 while this thread allocated none).

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use control::{ControlInput, Controller, TrainOptions, ValidParams, Vec3, train};

struct Counting;

thread_local! {
    // Const-initialized and without a destructor: reading it never allocates.
    static ARMED: Cell<bool> = const { Cell::new(false) };
}
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ARMED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_pose_step_allocates_nothing() {
    let demo = common::demonstration(3.0, 1000.0, 0.0);
    let q: Vec<[f64; 4]> = demo
        .times()
        .iter()
        .map(|t| {
            let r = nalgebra::UnitQuaternion::from_scaled_axis(Vec3::new(0.0, 0.2 * t, 0.1));
            [r.w, r.i, r.j, r.k]
        })
        .collect();
    let p = demo.positions().iter().map(|p| [p.x, p.y, p.z]).collect();
    let demo = control::Demonstration::with_orientation(demo.times().to_vec(), p, q).unwrap();
    let model = train(&demo, &TrainOptions::default()).unwrap();
    let mut c = Controller::new(model, ValidParams::default()).unwrap();
    let inputs: Vec<ControlInput> = (0..4000)
        .map(|i| {
            let s = i as f64 * 1e-3;
            ControlInput {
                p: Vec3::new(0.45 + 0.1 * s, -0.2, 0.3),
                v: Vec3::new(0.1, 0.0, 0.0),
                f_ext: Vec3::zeros(),
                dt: 1e-3,
                model: None,
                pose: Some(control::PoseInput {
                    q: nalgebra::UnitQuaternion::from_scaled_axis(Vec3::new(0.0, 0.1 * s, 0.1)),
                    w: Vec3::new(0.0, if i == 3000 { f64::NAN } else { 0.1 }, 0.0),
                    m_ext: Vec3::new(0.0, if i > 2000 { 3.0 } else { 0.0 }, 0.0),
                }),
            }
        })
        .collect();
    let mut outputs = Vec::with_capacity(inputs.len());
    ALLOCATIONS.store(0, Ordering::SeqCst);
    ARMED.with(|a| a.set(true));
    for i in &inputs {
        outputs.push(c.step(i));
    }
    c.reset();
    ARMED.with(|a| a.set(false));
    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), 0);
    // The sequence exercised the twist and the invalid input.
    assert!(outputs.iter().any(|o| o.pose.is_some_and(|p| p.k < 50.0)));
    assert!(
        outputs
            .iter()
            .any(|o| o.status == control::StepStatus::InvalidInput)
    );
}

#[test]
fn controller_step_allocates_nothing() {
    let model = train(
        &common::demonstration(3.0, 1000.0, 0.0),
        &TrainOptions::default(),
    )
    .unwrap();
    // With the disturbance observer on, and a model for most periods, so that it runs too.
    let mut params = control::ControllerParams::default();
    params.impedance.observer_hz = 1.0;
    let mut c = Controller::new(model, ValidParams::new(params).unwrap()).unwrap();
    c.set_force_bias(Vec3::new(0.0, 0.0, 1.0));
    // With the speed governor set, as the bridge sets it: its floor is computed every period.
    c.set_speed_limit(0.05);
    let cartesian = control::CartesianModel {
        lambda: nalgebra::Matrix3::from_diagonal(&Vec3::new(7.4, 2.9, 2.9)),
        coriolis: nalgebra::Matrix3::zeros(),
    };
    let inputs: Vec<ControlInput> = (0..4000)
        .map(|i| {
            let s = i as f64 * 1e-3;
            ControlInput {
                p: Vec3::new(0.45 + 0.1 * s, -0.2, 0.3 + 0.01 * (7.0 * s).sin()),
                v: Vec3::new(0.1, 0.0, 0.07 * (7.0 * s).cos()),
                f_ext: Vec3::new(if i > 2000 { 40.0 } else { 0.0 }, 0.0, 1.0),
                dt: if i == 3000 { f64::NAN } else { 1e-3 },
                model: (i < 3500).then_some(cartesian),
                pose: None,
            }
        })
        .collect();
    let mut outputs = Vec::with_capacity(inputs.len());
    // The remote operator's port runs beside it in the same period (robot-bridge's core).
    let mut teleop = control::Teleop::new(control::TeleopParams::default()).unwrap();
    let mut applied = Vec::with_capacity(inputs.len());

    ALLOCATIONS.store(0, Ordering::SeqCst);
    ARMED.with(|a| a.set(true));
    for (n, i) in inputs.iter().enumerate() {
        let requested = teleop.requested(&control::OperatorInput {
            force: Vec3::new(30.0, 0.0, if n > 1500 { 50.0 } else { 0.0 }),
            age: (n % 300) as f64 * 1e-3,
        });
        let requested = teleop.shape(&requested, 1e-3);
        let flow = teleop.meter(&requested, &i.v, &i.v, &[25.0; 3], 2010.0, 1e-3);
        let out = c.step(i);
        teleop.book(&out.e);
        applied.push(flow.alpha);
        outputs.push(out);
    }
    let observed = c.disturbance();
    c.reset();
    teleop.refill();
    ARMED.with(|a| a.set(false));
    assert!(observed != Vec3::zeros(), "the observer ran");

    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), 0);
    assert_eq!(outputs.len(), 4000);
    // The sequence exercised the interesting branches.
    assert!(outputs.iter().any(|o| o.k < 100.0));
    assert!(
        c.disturbance() == Vec3::zeros(),
        "reset forgets the estimate"
    );
    assert!(
        outputs
            .iter()
            .any(|o| o.status == control::StepStatus::InvalidInput)
    );
}

#[test]
fn a_dmp_with_orientation_advances_and_resets_without_allocating() {
    let demo = common::demonstration(3.0, 500.0, 0.0);
    let q: Vec<[f64; 4]> = demo
        .times()
        .iter()
        .map(|t| {
            let half = 0.1 * t;
            [half.cos(), 0.0, half.sin(), 0.0]
        })
        .collect();
    let p: Vec<[f64; 3]> = demo.positions().iter().map(|p| [p.x, p.y, p.z]).collect();
    let with = control::Demonstration::with_orientation(demo.times().to_vec(), p, q).unwrap();
    let mut dmp = control::Dmp::new(train(&with, &TrainOptions::default()).unwrap());
    let mut angles = Vec::with_capacity(3000);

    ALLOCATIONS.store(0, Ordering::SeqCst);
    ARMED.with(|a| a.set(true));
    for _ in 0..3000 {
        dmp.advance(3.0, 1.0, 1e-3);
        angles.push(dmp.orientation().map_or(0.0, |o| o.angle()));
    }
    dmp.reset();
    ARMED.with(|a| a.set(false));

    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), 0);
    // 0.6 rad about y by the end: the orientation part ran.
    assert!((angles[2999] - 0.6).abs() < 0.01, "{}", angles[2999]);
    let start = dmp.model().orientation().unwrap().start();
    assert!(dmp.orientation().unwrap().angle_to(&start) < 1e-12);
}
