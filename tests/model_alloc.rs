//! The model's per-tick evaluations allocate nothing: a counting global allocator
//! watches the calling thread while every evaluation method runs.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use graspd::model::{Frame, JointVector, PandaModel};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static WATCHING: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if WATCHING.with(Cell::get) {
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
        if WATCHING.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn evaluations_do_not_allocate() {
    let model = PandaModel::embedded().expect("model");
    let q = JointVector::from([0.1, -0.6, 0.2, -2.1, 0.3, 1.7, 0.6]);
    let qd = JointVector::from([0.3, -0.2, 0.4, 0.5, -0.6, 0.7, -0.8]);
    let mut sink = 0.0;
    // Prove the counter counts: a Vec allocates while watched.
    WATCHING.with(|w| w.set(true));
    let v: Vec<f64> = Vec::with_capacity(4);
    WATCHING.with(|w| w.set(false));
    assert_eq!(ALLOCATIONS.swap(0, Ordering::Relaxed), 1);
    drop(v);

    WATCHING.with(|w| w.set(true));
    for frame in [Frame::Flange, Frame::Hand, Frame::Tcp] {
        let t = model.terms(&q, &qd, frame);
        sink += t.mass[(0, 0)] + t.jacobian[(0, 0)] + t.coriolis[0] + t.gravity[1];
        sink += model.pose(&q, frame).translation.x + model.jacobian(&q, frame)[(1, 1)];
    }
    sink += model.mass_matrix(&q)[(2, 2)] + model.coriolis(&q, &qd)[3] + model.gravity(&q)[4];
    sink += model.inverse_dynamics(&q, &qd, &qd)[5] + model.forward_dynamics(&q, &qd, &qd)[6];
    sink += model.kinetic_energy(&q, &qd) + model.potential_energy(&q);
    let mut bad = q;
    bad[0] = f64::NAN;
    sink += model.forward_dynamics(&bad, &qd, &qd)[0];
    WATCHING.with(|w| w.set(false));
    assert_eq!(
        ALLOCATIONS.load(Ordering::Relaxed),
        0,
        "evaluations allocated"
    );
    assert!(sink.is_finite());
}
