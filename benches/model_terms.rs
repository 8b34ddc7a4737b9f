//! Criterion bench of the hand-written Panda model: the full set the control law
//! needs per tick (`terms`: FK + Jacobian + M + C q̇ + G for one frame), the mass
//! matrix alone and forward dynamics (CRBA + RNEA + Cholesky solve).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use graspd::model::{Frame, JointVector, PandaModel};

fn bench_model(c: &mut Criterion) {
    let model = PandaModel::embedded().expect("embedded model");
    let q = JointVector::from([0.1, -0.6, 0.2, -2.1, 0.3, 1.7, 0.6]);
    let qd = JointVector::from([0.3, -0.2, 0.4, 0.5, -0.6, 0.7, -0.8]);
    let tau = JointVector::from([1.0, -2.0, 0.5, 3.0, -0.4, 0.3, 0.1]);
    c.bench_function("model_terms/terms_tcp", |b| {
        b.iter(|| model.terms(black_box(&q), black_box(&qd), black_box(Frame::Tcp)))
    });
    c.bench_function("model_terms/mass_matrix", |b| {
        b.iter(|| model.mass_matrix(black_box(&q)))
    });
    c.bench_function("model_terms/forward_dynamics", |b| {
        b.iter(|| model.forward_dynamics(black_box(&q), black_box(&qd), black_box(&tau)))
    });
    c.bench_function("model_terms/inverse_dynamics", |b| {
        b.iter(|| model.inverse_dynamics(black_box(&q), black_box(&qd), black_box(&tau)))
    });
}

criterion_group!(benches, bench_model);
criterion_main!(benches);
