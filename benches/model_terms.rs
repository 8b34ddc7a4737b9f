//! Criterion bench of the hand-written Panda model: the full set the control law
//! needs per tick (`terms`: FK + Jacobian + M + C q̇ + G for one frame), the mass
//! matrix alone and forward dynamics (CRBA + RNEA + Cholesky solve). For scale, the
//! same full set from `dynibo` (the reference of `tests/model_reference.rs`, 9 DOF
//! with the fingers) runs under the same load.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use graspd::model::{EMBEDDED_PANDA_URDF, Frame, JointVector, PandaModel};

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

    // dynibo refuses <mimic>: the same URDF without it (9 DOF, fingers at 0).
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("panda.urdf");
    let text = EMBEDDED_PANDA_URDF.replace(r#"<mimic joint="panda_finger_joint1"/>"#, "");
    std::fs::write(&path, text).expect("write URDF");
    let mut robot = dynibo::Robot::from_urdf(&path).expect("dynibo model");
    let n = robot.generalized_count();
    let tcp = robot.link_id("panda_hand_tcp").expect("tcp link");
    let mut fq = vec![0.0; n];
    let mut fqd = vec![0.0; n];
    fq[..7].copy_from_slice(q.as_slice());
    fqd[..7].copy_from_slice(qd.as_slice());
    let (mut jac, mut mass, mut cor, mut grav) = (
        vec![0.0; 6 * n],
        vec![0.0; n * n],
        vec![0.0; n],
        vec![0.0; n],
    );
    c.bench_function("model_terms/dynibo_full_set_tcp", |b| {
        b.iter(|| {
            let pose = robot.forward_kinematics(black_box(&fq), tcp).expect("fk");
            robot.jacobian(&fq, tcp, &mut jac).expect("jacobian");
            robot.mass_matrix(&fq, &mut mass).expect("mass");
            robot
                .velocity_product_forces(&fq, black_box(&fqd), &mut cor)
                .expect("C qd");
            robot.gravity(&fq, &[], &mut grav).expect("gravity");
            black_box((pose, &jac, &mass, &cor, &grav));
        })
    });
}

criterion_group!(benches, bench_model);
criterion_main!(benches);
