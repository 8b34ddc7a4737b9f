//! DMP costs: learning 1000 kernels (LWR) from 2000- and 3000-sample demonstrations,
//! one 1 ms step of the position + orientation DMP, one trajectory lookup of the
//! 1 kHz loop, and precomputing a whole 2 s rollout.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use graspd::motion::synthetic::{DemoShape, min_jerk_demo};
use graspd::motion::{CartesianDmp, Goal, MotionConfig, RolloutSpec};

fn demo(samples: usize) -> graspd::motion::Demonstration {
    let shape = DemoShape {
        duration_s: (samples - 1) as f64 / 1000.0,
        ..DemoShape::default()
    };
    min_jerk_demo(&shape)
}

fn learning(c: &mut Criterion) {
    let config = MotionConfig::default();
    for samples in [2001, 3001] {
        let d = demo(samples);
        c.bench_function(&format!("learn 1000 kernels, {samples} samples"), |b| {
            b.iter(|| CartesianDmp::learn(black_box(&d), &config).map(|m| m.demo_duration()))
        });
    }
}

fn stepping(c: &mut Criterion) {
    let d = demo(2001);
    let dmp = CartesianDmp::learn(&d, &MotionConfig::default()).expect("learns");
    let (start, goal) = (d.start(), d.end());
    let mut s = dmp.stepper(start, goal, 2.0).expect("stepper");
    c.bench_function("step 1 ms (position + orientation)", |b| {
        b.iter(|| {
            if s.time() > 1.99 {
                s = dmp.stepper(start, goal, 2.0).expect("stepper");
            }
            black_box(s.step(black_box(1e-3)))
        })
    });

    let spec = RolloutSpec {
        start,
        goal: Goal::Difference,
        duration_s: None,
        dt_s: 1e-3,
    };
    c.bench_function("precompute 2 s rollout at 1 kHz", |b| {
        b.iter(|| dmp.rollout(black_box(&spec)).map(|t| t.len()))
    });

    let traj = dmp.rollout(&spec).expect("rollout");
    let mut t = 0.0;
    c.bench_function("trajectory sample (1 kHz loop lookup)", |b| {
        b.iter(|| {
            t = if t > 2.2 { 0.0 } else { t + 0.000_999_7 };
            black_box(traj.sample(black_box(t)))
        })
    });
}

criterion_group!(benches, learning, stepping);
criterion_main!(benches);
