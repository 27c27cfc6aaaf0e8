//! `Controller::step` must not allocate: a counting global allocator proves it.
//!
//! This file holds a single test so that no other test thread allocates while counting.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use control::{ControlInput, Controller, ControllerParams, TrainOptions, Vec3, train};

struct Counting;

static ARMED: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.load(Ordering::Relaxed) {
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
        if ARMED.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn controller_step_allocates_nothing() {
    let model = train(
        &common::demonstration(3.0, 1000.0, 0.0),
        &TrainOptions::default(),
    )
    .unwrap();
    let mut c = Controller::new(model, ControllerParams::default()).unwrap();
    let inputs: Vec<ControlInput> = (0..4000)
        .map(|i| {
            let s = i as f64 * 1e-3;
            ControlInput {
                p: Vec3::new(0.45 + 0.1 * s, -0.2, 0.3 + 0.01 * (7.0 * s).sin()),
                v: Vec3::new(0.1, 0.0, 0.07 * (7.0 * s).cos()),
                f_ext: Vec3::new(if i > 2000 { 40.0 } else { 0.0 }, 0.0, 1.0),
                dt: if i == 3000 { f64::NAN } else { 1e-3 },
                model: None,
            }
        })
        .collect();
    let mut outputs = Vec::with_capacity(inputs.len());

    ALLOCATIONS.store(0, Ordering::SeqCst);
    ARMED.store(true, Ordering::SeqCst);
    for i in &inputs {
        outputs.push(c.step(i));
    }
    c.reset();
    ARMED.store(false, Ordering::SeqCst);

    assert_eq!(ALLOCATIONS.load(Ordering::SeqCst), 0);
    assert_eq!(outputs.len(), 4000);
    // The sequence exercised the interesting branches.
    assert!(outputs.iter().any(|o| o.k < 100.0));
    assert!(
        outputs
            .iter()
            .any(|o| o.status == control::StepStatus::InvalidInput)
    );
}
