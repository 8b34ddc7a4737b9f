//! The real-time paths of the motion module allocate nothing: the trajectory lookup
//! the 1 kHz loop makes, a DMP step, and a teach-mode recording row. Checked with a
//! counting global allocator (per thread, so parallel tests do not interfere).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use graspd::motion::synthetic::{DemoShape, min_jerk_demo};
use graspd::motion::{CartesianDmp, DemoRecorder, Goal, MotionConfig, RolloutSpec};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

#[test]
fn real_time_paths_do_not_allocate() {
    let demo = min_jerk_demo(&DemoShape::default());
    let dmp = CartesianDmp::learn(&demo, &MotionConfig::default()).unwrap();
    let traj = dmp
        .rollout(&RolloutSpec {
            start: demo.start(),
            goal: Goal::Difference,
            duration_s: None,
            dt_s: 1e-3,
        })
        .unwrap();
    // The counter works: making a vector is counted.
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);

    let mut sum = 0.0;
    let n = allocations_in(|| {
        for k in 0..3000 {
            let (p, q) = traj.sample(k as f64 * 1e-3);
            sum += p.x + q.w;
        }
    });
    assert_eq!(n, 0, "trajectory sampling allocated");

    let mut stepper = dmp.stepper(demo.start(), demo.end(), 2.0).unwrap();
    let n = allocations_in(|| {
        for _ in 0..2000 {
            sum += stepper.step(1e-3).position.x;
        }
    });
    assert_eq!(n, 0, "DMP stepping allocated");

    let mut rec = DemoRecorder::new(1000, vec!["robot: test".into()]);
    let n = allocations_in(|| {
        for k in 0..1500 {
            let (p, q) = traj.sample(k as f64 * 1e-3);
            rec.push(k as f64 * 1e-3, graspd::motion::Pose::new(p, q));
        }
    });
    assert_eq!(n, 0, "recording allocated");
    assert_eq!((rec.len(), rec.dropped()), (1000, 500));
    assert!(sum.is_finite());
}
