//! The hand-written Panda model against independent references on the shipped URDF:
//! Franka's Craig DH table (kinematics) and the `dynibo` crate (kinematics and
//! dynamics; the data README reports it matched Pinocchio to 4e-14 here).
//!
//! dynibo differs from graspd's model in three documented ways, handled here:
//! - it refuses `<mimic>` joints, so it gets the same URDF with the `<mimic>` tag of
//!   `panda_finger_joint2` removed: 9 DOF (7 arm + 2 fingers). With the fingers at
//!   q = 0, q̇ = 0, q̈ = 0 the arm block of its M, C q̇, G and inverse dynamics equals
//!   the 7-DOF model with the fingers rigidly lumped into link 7 (graspd's model);
//!   its forward dynamics does not (its fingers are free to accelerate), so forward
//!   dynamics is compared on a second copy where both finger joints are `fixed`;
//! - its gravity is fixed at 9.80665 m/s²: its G is scaled by 9.81 / 9.80665;
//! - its Jacobian is column-major with the angular rows first: reordered.

use std::f64::consts::FRAC_PI_2;
use std::path::Path;

use graspd::model::{
    DOF, EMBEDDED_PANDA_URDF, Frame, Jacobian, JointVector, MassMatrix, PandaModel,
};
use nalgebra::{Isometry3, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

const G_SCALE: f64 = 9.81 / 9.80665;
const TOL: f64 = 1e-9;

const FINGER_MIMIC: &str = r#"<mimic joint="panda_finger_joint1"/>"#;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write temp URDF");
    path
}

/// dynibo on the shipped URDF (mimic removed) and graspd's indices of the arm joints in it.
struct Reference {
    robot: dynibo::Robot,
    arm: [usize; DOF],
    n: usize,
}

fn reference(urdf: &str) -> Reference {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = write(dir.path(), "panda.urdf", urdf);
    let robot = dynibo::Robot::from_urdf(&path).expect("dynibo loads the URDF");
    let n = robot.generalized_count();
    let names: Vec<String> = (0..n)
        .map(|i| robot.joint_name(i).expect("joint").to_owned())
        .collect();
    let arm = std::array::from_fn(|j| {
        let name = format!("panda_joint{}", j + 1);
        names
            .iter()
            .position(|x| *x == name)
            .expect("arm joint in dynibo's model")
    });
    Reference { robot, arm, n }
}

fn full_q(r: &Reference, q: &JointVector) -> Vec<f64> {
    let mut out = vec![0.0; r.n];
    for j in 0..DOF {
        out[r.arm[j]] = q[j];
    }
    out
}

fn arm_vector(r: &Reference, v: &[f64]) -> JointVector {
    JointVector::from_fn(|j, _| v[r.arm[j]])
}

fn random_q(rng: &mut SmallRng, model: &PandaModel) -> JointVector {
    let l = model.limits();
    JointVector::from_fn(|i, _| rng.random_range(l.q_min[i]..l.q_max[i]))
}

fn random_qd(rng: &mut SmallRng, model: &PandaModel) -> JointVector {
    let l = model.limits();
    JointVector::from_fn(|i, _| rng.random_range(-l.qd_max[i]..l.qd_max[i]))
}

fn link_of(frame: Frame) -> &'static str {
    match frame {
        Frame::Flange => "panda_link8",
        Frame::Hand => "panda_hand",
        Frame::Tcp => "panda_hand_tcp",
    }
}

const FRAMES: [Frame; 3] = [Frame::Flange, Frame::Hand, Frame::Tcp];

/// Largest deviation seen per quantity, printed for the record.
#[derive(Default, Debug)]
struct MaxDev {
    pose: f64,
    jacobian: f64,
    mass: f64,
    coriolis: f64,
    gravity: f64,
    inverse_dynamics: f64,
    forward_dynamics: f64,
}

fn max_abs(a: impl IntoIterator<Item = f64>) -> f64 {
    a.into_iter().fold(0.0, |m, x| m.max(x.abs()))
}

#[test]
fn agrees_with_dynibo_on_the_shipped_urdf() {
    assert!(EMBEDDED_PANDA_URDF.contains(FINGER_MIMIC));
    let mut r = reference(&EMBEDDED_PANDA_URDF.replace(FINGER_MIMIC, ""));
    assert_eq!(
        r.n,
        DOF + 2,
        "dynibo sees the 7 arm joints and the 2 fingers"
    );
    let model = PandaModel::embedded().expect("model");
    let mut rng = SmallRng::seed_from_u64(20);
    let mut dev = MaxDev::default();
    let mut configs: Vec<JointVector> = vec![JointVector::zeros()];
    configs.push(JointVector::from([
        0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785,
    ]));
    configs.extend((0..20).map(|_| random_q(&mut rng, &model)));
    for q in &configs {
        let qd = random_qd(&mut rng, &model);
        let qdd = JointVector::from_fn(|_, _| rng.random_range(-10.0..10.0));
        let (fq, fqd, fqdd) = (full_q(&r, q), full_q(&r, &qd), full_q(&r, &qdd));

        for frame in FRAMES {
            let ours = model.terms(q, &qd, frame);
            let link = r.robot.link_id(link_of(frame)).expect("link");
            let pose: Isometry3<f64> = r.robot.forward_kinematics(&fq, link).expect("fk");
            let dp = (pose.translation.vector - ours.pose.translation.vector).norm();
            let dr = pose.rotation.angle_to(&ours.pose.rotation);
            dev.pose = dev.pose.max(dp).max(dr);

            let mut jac = vec![0.0; 6 * r.n];
            r.robot.jacobian(&fq, link, &mut jac).expect("jacobian");
            // dynibo: column-major, rows [ω; v]. graspd: rows [v; ω].
            let theirs = Jacobian::from_fn(|row, col| {
                let dyn_row = if row < 3 { row + 3 } else { row - 3 };
                jac[r.arm[col] * 6 + dyn_row]
            });
            dev.jacobian = dev.jacobian.max((theirs - ours.jacobian).abs().max());
            // The finger columns of the tcp Jacobian are zero: the fingers do not move it.
            if frame != Frame::Flange {
                for extra in (0..r.n).filter(|c| !r.arm.contains(c)) {
                    assert!(max_abs(jac[extra * 6..extra * 6 + 6].iter().copied()) < 1e-15);
                }
            }
        }

        let mut mass = vec![0.0; r.n * r.n];
        r.robot.mass_matrix(&fq, &mut mass).expect("mass matrix");
        let theirs = MassMatrix::from_fn(|i, j| mass[r.arm[j] * r.n + r.arm[i]]);
        dev.mass = dev.mass.max((theirs - model.mass_matrix(q)).abs().max());

        let mut c = vec![0.0; r.n];
        r.robot
            .velocity_product_forces(&fq, &fqd, &mut c)
            .expect("C qd");
        dev.coriolis = dev
            .coriolis
            .max((arm_vector(&r, &c) - model.coriolis(q, &qd)).abs().max());

        let mut g = vec![0.0; r.n];
        r.robot.gravity(&fq, &[], &mut g).expect("gravity");
        let g_theirs = arm_vector(&r, &g);
        dev.gravity = dev
            .gravity
            .max((g_theirs * G_SCALE - model.gravity(q)).abs().max());

        let mut tau = vec![0.0; r.n];
        r.robot
            .inverse_dynamics(&fq, &fqd, &fqdd, &[], &mut tau)
            .expect("inverse dynamics");
        let tau_theirs = arm_vector(&r, &tau) + g_theirs * (G_SCALE - 1.0);
        dev.inverse_dynamics = dev.inverse_dynamics.max(
            (tau_theirs - model.inverse_dynamics(q, &qd, &qdd))
                .abs()
                .max(),
        );
    }

    // Forward dynamics on the copy whose fingers are fixed joints (7 DOF in dynibo too).
    let fixed = EMBEDDED_PANDA_URDF
        .replace(FINGER_MIMIC, "")
        .replace(
            r#"<joint name="panda_finger_joint1" type="prismatic">"#,
            r#"<joint name="panda_finger_joint1" type="fixed">"#,
        )
        .replace(
            r#"<joint name="panda_finger_joint2" type="prismatic">"#,
            r#"<joint name="panda_finger_joint2" type="fixed">"#,
        );
    let mut r7 = reference(&fixed);
    assert_eq!(r7.n, DOF);
    for q in &configs {
        let qd = random_qd(&mut rng, &model);
        let tau =
            JointVector::from_fn(|j, _| rng.random_range(-0.5..0.5) * model.limits().tau_max[j]);
        let (fq, fqd) = (full_q(&r7, q), full_q(&r7, &qd));
        let mut g = vec![0.0; DOF];
        r7.robot.gravity(&fq, &[], &mut g).expect("gravity");
        // Same physics at |g| = 9.81: give dynibo the torque that removes its gravity difference.
        let tau_dyn = tau - arm_vector(&r7, &g) * (G_SCALE - 1.0);
        let mut qdd = vec![0.0; DOF];
        r7.robot
            .forward_dynamics(&fq, &fqd, &full_q(&r7, &tau_dyn), &[], &mut qdd)
            .expect("forward dynamics");
        let ours = model.forward_dynamics(q, &qd, &tau);
        // Accelerations are ~1e2 rad/s² at most; compare relative to their size.
        let scale = 1.0 + ours.abs().max();
        dev.forward_dynamics = dev
            .forward_dynamics
            .max((arm_vector(&r7, &qdd) - ours).abs().max() / scale);
    }

    eprintln!(
        "max deviation from dynibo over {} configurations: {dev:?}",
        configs.len()
    );
    assert!(dev.pose < TOL, "{dev:?}");
    assert!(dev.jacobian < TOL, "{dev:?}");
    assert!(dev.mass < TOL, "{dev:?}");
    assert!(dev.coriolis < TOL, "{dev:?}");
    assert!(dev.gravity < TOL, "{dev:?}");
    assert!(dev.inverse_dynamics < TOL, "{dev:?}");
    assert!(dev.forward_dynamics < TOL, "{dev:?}");
}

/// Franka's Craig (modified) DH: T = Rx(α) Tx(a) Rz(θ) Tz(d), flange row with θ = 0.
fn dh_flange(q: &JointVector) -> Isometry3<f64> {
    const A: [f64; 8] = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088, 0.0];
    const D: [f64; 8] = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0, 0.107];
    const ALPHA: [f64; 8] = [
        0.0, -FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, 0.0,
    ];
    (0..8).fold(Isometry3::identity(), |t, i| {
        let theta = if i < DOF { q[i] } else { 0.0 };
        t * Isometry3::rotation(Vector3::x() * ALPHA[i])
            * Isometry3::translation(A[i], 0.0, 0.0)
            * Isometry3::rotation(Vector3::z() * theta)
            * Isometry3::translation(0.0, 0.0, D[i])
    })
}

#[test]
fn tcp_matches_the_dh_table_at_franka_ready_pose() {
    // libfranka's "ready" pose; tcp = flange · Rz(−π/4) · Tz(0.1034).
    let model = PandaModel::embedded().expect("model");
    let q = JointVector::from([
        0.0,
        -FRAC_PI_2 / 2.0,
        0.0,
        -3.0 * FRAC_PI_2 / 2.0,
        0.0,
        FRAC_PI_2,
        FRAC_PI_2 / 2.0,
    ]);
    let expected = dh_flange(&q)
        * Isometry3::rotation(Vector3::z() * -std::f64::consts::FRAC_PI_4)
        * Isometry3::translation(0.0, 0.0, 0.1034);
    let pose = model.pose(&q, Frame::Tcp);
    assert!((pose.translation.vector - expected.translation.vector).norm() < 1e-12);
    assert!(pose.rotation.angle_to(&expected.rotation) < 1e-12);
    // In the ready pose the tcp points straight down, about 0.48 m above the base.
    assert!((pose.rotation * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-3);
    assert!(
        (pose.translation.x - 0.3069).abs() < 1e-3,
        "{}",
        pose.translation.x
    );
    assert!(pose.translation.y.abs() < 1e-12);
    assert!(
        (pose.translation.z - 0.4869).abs() < 1e-3,
        "{}",
        pose.translation.z
    );
}
