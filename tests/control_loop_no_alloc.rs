//! Proof that a tick of the 1 kHz loop allocates nothing: a counting global
//! allocator (as copper-rs does) around `ControlLoop::run` on the simulated robot,
//! while the target moves and the safety layer is busy.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use graspd::config::Config;
use graspd::control::{CartesianTarget, ControlCommand, ControlLoop};
use graspd::model::{JointVector, PandaModel};
use graspd::robot::{SimRobot, SimRobotOptions};
use nalgebra::Vector3;

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ticks_do_not_allocate() {
    let mut config = Config::embedded_sim().expect("config");
    // No target smoothing: the step saturates the rate limiter, so its path runs too.
    config.control.impedance.target_smoothing = 1.0;
    let model = PandaModel::embedded().expect("model");
    let home = JointVector::from(config.robot.home_q);
    let pose = model.pose(&home, config.robot.frame);
    let robot = SimRobot::new(
        model.clone(),
        SimRobotOptions::from_config(&config.sim, home),
    );
    let (mut control, mut link) = ControlLoop::new(&config, model, robot).expect("loop");
    let stop = AtomicBool::new(false);
    control.run(&stop, Some(10)); // warm-up outside the measurement

    let before = ALLOCATIONS.load(Ordering::Relaxed);
    link.send(ControlCommand::Track(CartesianTarget {
        position: pose.translation.vector + Vector3::new(0.1, 0.05, -0.05),
        orientation: pose.rotation,
        gains: None,
    }));
    control.run(&stop, Some(2000));
    link.send(ControlCommand::Rest);
    control.run(&stop, Some(1000));
    let during = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert!(control.stats().ticks >= 3000);
    assert!(
        control.stats().safety.rate_limited.iter().sum::<u64>() > 0,
        "safety stages exercised"
    );
    assert_eq!(during, 0, "{during} allocations in 3000 ticks");
}
