//! Unit tests of the Panda model: kinematics against Franka's DH table, the
//! Jacobian and energies against finite differences, and the structural
//! identities of rigid-body dynamics (M SPD, Ṁ − 2C skew, RNEA = M q̈ + C q̇ + G).

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Isometry3, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use super::*;

fn model() -> PandaModel {
    PandaModel::embedded().expect("the embedded URDF must build")
}

/// A random configuration strictly inside the joint limits.
fn random_q(rng: &mut SmallRng, limits: &JointLimits) -> JointVector {
    JointVector::from_fn(|i, _| {
        let margin = 0.02 * (limits.q_max[i] - limits.q_min[i]);
        rng.random_range(limits.q_min[i] + margin..limits.q_max[i] - margin)
    })
}

fn random_qd(rng: &mut SmallRng, limits: &JointLimits) -> JointVector {
    JointVector::from_fn(|i, _| rng.random_range(-limits.qd_max[i]..limits.qd_max[i]))
}

fn random_qdd(rng: &mut SmallRng) -> JointVector {
    JointVector::from_fn(|_, _| rng.random_range(-10.0..10.0))
}

/// Craig (modified) DH from Franka's documentation: T = Rx(α) Tx(a) Rz(θ) Tz(d).
fn dh_flange(q: &JointVector) -> Isometry3<f64> {
    const A: [f64; 8] = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088, 0.0];
    const D: [f64; 8] = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0, 0.107];
    const ALPHA: [f64; 8] = [
        0.0, -FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, 0.0,
    ];
    let mut t = Isometry3::identity();
    for i in 0..8 {
        let theta = if i < 7 { q[i] } else { 0.0 };
        t = t
            * Isometry3::rotation(Vector3::x() * ALPHA[i])
            * Isometry3::translation(A[i], 0.0, 0.0)
            * Isometry3::rotation(Vector3::z() * theta)
            * Isometry3::translation(0.0, 0.0, D[i]);
    }
    t
}

fn dh_frame(q: &JointVector, frame: Frame) -> Isometry3<f64> {
    let hand = dh_flange(q) * Isometry3::rotation(Vector3::z() * -std::f64::consts::FRAC_PI_4);
    match frame {
        Frame::Flange => dh_flange(q),
        Frame::Hand => hand,
        Frame::Tcp => hand * Isometry3::translation(0.0, 0.0, 0.1034),
    }
}

fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

const FRAMES: [Frame; 3] = [Frame::Flange, Frame::Hand, Frame::Tcp];

#[test]
fn zero_pose_matches_dh_table() {
    let m = model();
    let q = JointVector::zeros();
    // At q = 0 the arm stands up: flange at x = a7, z = d1 + d3 + d5 − d_flange, pointing down.
    let flange = m.pose(&q, Frame::Flange);
    assert!((flange.translation.vector - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-12);
    assert!((flange.rotation * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    for frame in FRAMES {
        let (dp, dr) = pose_error(&m.pose(&q, frame), &dh_frame(&q, frame));
        assert!(dp < 1e-12 && dr < 1e-12, "{frame:?}: {dp} m, {dr} rad");
    }
}

#[test]
fn fk_matches_dh_on_random_configurations() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(1);
    for _ in 0..50 {
        let q = random_q(&mut rng, m.limits());
        for frame in FRAMES {
            let (dp, dr) = pose_error(&m.pose(&q, frame), &dh_frame(&q, frame));
            assert!(
                dp < 1e-12 && dr < 1e-12,
                "{frame:?} at {q:?}: {dp} m, {dr} rad"
            );
        }
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(2);
    let h = 1e-6;
    for _ in 0..20 {
        let q = random_q(&mut rng, m.limits());
        for frame in FRAMES {
            let jac = m.jacobian(&q, frame);
            for j in 0..DOF {
                let mut qp = q;
                let mut qm = q;
                qp[j] += h;
                qm[j] -= h;
                let (tp, tm) = (m.pose(&qp, frame), m.pose(&qm, frame));
                let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
                // Relative rotation in base axes: R+ R−ᵀ = exp([ω] 2h).
                let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
                let lin = jac.fixed_view::<3, 1>(0, j).into_owned();
                let ang = jac.fixed_view::<3, 1>(3, j).into_owned();
                assert!((lin - v).norm() < 1e-8, "{frame:?} linear column {j}");
                assert!((ang - w).norm() < 1e-8, "{frame:?} angular column {j}");
            }
        }
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(3);
    for _ in 0..100 {
        let q = random_q(&mut rng, m.limits());
        let mm = m.mass_matrix(&q);
        assert!((mm - mm.transpose()).abs().max() < 1e-15);
        let eig = mm.symmetric_eigenvalues();
        let min = eig.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(min > 1e-4, "smallest eigenvalue {min} at {q:?}");
    }
}

/// dM/dq_k by central differences.
fn mass_matrix_derivatives(m: &PandaModel, q: &JointVector, h: f64) -> [MassMatrix; DOF] {
    std::array::from_fn(|k| {
        let mut qp = *q;
        let mut qm = *q;
        qp[k] += h;
        qm[k] -= h;
        (m.mass_matrix(&qp) - m.mass_matrix(&qm)) / (2.0 * h)
    })
}

#[test]
fn mdot_minus_2c_is_skew_along_the_velocity() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(4);
    let h = 1e-6;
    for _ in 0..50 {
        let q = random_q(&mut rng, m.limits());
        let qd = random_qd(&mut rng, m.limits());
        // Ṁ = dM/dt along q̇, by central differences.
        let mdot = (m.mass_matrix(&(q + qd * h)) - m.mass_matrix(&(q - qd * h))) / (2.0 * h);
        let a = qd.dot(&(mdot * qd));
        let b = 2.0 * qd.dot(&m.coriolis(&q, &qd));
        assert!(
            (a - b).abs() < 1e-7 * (1.0 + a.abs()),
            "q̇ᵀ Ṁ q̇ = {a}, 2 q̇ᵀ C q̇ = {b}"
        );
    }
}

#[test]
fn coriolis_matches_christoffel_symbols_of_the_mass_matrix() {
    // C_ij = Σ_k ½ (∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i) q̇_k: RNEA against CRBA.
    let m = model();
    let mut rng = SmallRng::seed_from_u64(5);
    for _ in 0..20 {
        let q = random_q(&mut rng, m.limits());
        let qd = random_qd(&mut rng, m.limits());
        let dm = mass_matrix_derivatives(&m, &q, 1e-6);
        let c = MassMatrix::from_fn(|i, j| {
            (0..DOF)
                .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k])
                .sum()
        });
        let mdot = MassMatrix::from_fn(|i, j| (0..DOF).map(|k| dm[k][(i, j)] * qd[k]).sum());
        let skew = mdot - c * 2.0;
        assert!((skew + skew.transpose()).abs().max() < 1e-7);
        let diff = (c * qd - m.coriolis(&q, &qd)).abs().max();
        assert!(
            diff < 1e-7,
            "C q̇ differs from the Christoffel form by {diff}"
        );
    }
}

#[test]
fn coriolis_is_quadratic_in_velocity() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(6);
    let q = random_q(&mut rng, m.limits());
    let qd = random_qd(&mut rng, m.limits());
    let c1 = m.coriolis(&q, &qd);
    assert!((m.coriolis(&q, &(qd * 2.0)) - c1 * 4.0).abs().max() < 1e-12);
    assert!((m.coriolis(&q, &(-qd)) - c1).abs().max() < 1e-13);
    assert_eq!(m.coriolis(&q, &JointVector::zeros()), JointVector::zeros());
}

#[test]
fn inverse_dynamics_is_m_qdd_plus_c_plus_g() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(7);
    for _ in 0..50 {
        let q = random_q(&mut rng, m.limits());
        let qd = random_qd(&mut rng, m.limits());
        let qdd = random_qdd(&mut rng);
        let tau = m.inverse_dynamics(&q, &qd, &qdd);
        let expected = m.mass_matrix(&q) * qdd + m.coriolis(&q, &qd) + m.gravity(&q);
        assert!((tau - expected).abs().max() < 1e-11, "{tau} vs {expected}");
    }
}

#[test]
fn gravity_equals_static_inverse_dynamics_and_joint1_carries_none() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(8);
    let zero = JointVector::zeros();
    for _ in 0..20 {
        let q = random_q(&mut rng, m.limits());
        let g = m.gravity(&q);
        assert!((g - m.inverse_dynamics(&q, &zero, &zero)).abs().max() < 1e-12);
        // Joint 1's axis is vertical: gravity has no moment about it.
        assert!(g[0].abs() < 1e-12);
        assert!(g.norm() > 1e-3);
    }
}

#[test]
fn forward_dynamics_inverts_inverse_dynamics() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(9);
    for _ in 0..50 {
        let q = random_q(&mut rng, m.limits());
        let qd = random_qd(&mut rng, m.limits());
        let qdd = random_qdd(&mut rng);
        let tau = m.inverse_dynamics(&q, &qd, &qdd);
        let back = m.forward_dynamics(&q, &qd, &tau);
        assert!((back - qdd).abs().max() < 1e-8, "{back} vs {qdd}");
    }
}

#[test]
fn forward_dynamics_with_gravity_and_extra_is_bit_for_bit_the_summed_torque() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(11);
    for _ in 0..50 {
        let q = random_q(&mut rng, m.limits());
        let qd = random_qd(&mut rng, m.limits());
        let tau = random_qdd(&mut rng);
        let extra = random_qdd(&mut rng);
        let summed = (tau + m.gravity(&q)) + extra;
        assert_eq!(
            m.forward_dynamics_with(&q, &qd, &tau, true, Some(&extra)),
            m.forward_dynamics(&q, &qd, &summed)
        );
        assert_eq!(
            m.forward_dynamics_with(&q, &qd, &tau, false, None),
            m.forward_dynamics(&q, &qd, &tau)
        );
        assert_eq!(
            m.forward_dynamics_with(&q, &qd, &tau, true, None),
            m.forward_dynamics(&q, &qd, &(tau + m.gravity(&q)))
        );
    }
}

#[test]
fn forward_dynamics_of_non_finite_state_is_zero_not_a_panic() {
    let m = model();
    let mut q = JointVector::zeros();
    q[2] = f64::NAN;
    let qdd = m.forward_dynamics(&q, &JointVector::zeros(), &JointVector::zeros());
    assert_eq!(qdd, JointVector::zeros());
}

#[test]
fn gravity_is_the_gradient_of_potential_energy() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(10);
    let h = 1e-6;
    for _ in 0..20 {
        let q = random_q(&mut rng, m.limits());
        let g = m.gravity(&q);
        for k in 0..DOF {
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            let grad = (m.potential_energy(&qp) - m.potential_energy(&qm)) / (2.0 * h);
            assert!(
                (grad - g[k]).abs() < 1e-7,
                "joint {k}: dV/dq {grad} vs G {}",
                g[k]
            );
        }
    }
}

#[test]
fn kinetic_energy_is_half_qd_m_qd() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(11);
    for _ in 0..50 {
        let q = random_q(&mut rng, m.limits());
        let qd = random_qd(&mut rng, m.limits());
        let from_m = 0.5 * qd.dot(&(m.mass_matrix(&q) * qd));
        let direct = m.kinetic_energy(&q, &qd);
        assert!(
            (from_m - direct).abs() < 1e-12 * (1.0 + direct),
            "{from_m} vs {direct}"
        );
        assert!(direct > 0.0);
    }
}

#[test]
fn terms_equal_the_separate_evaluations() {
    let m = model();
    let mut rng = SmallRng::seed_from_u64(12);
    let q = random_q(&mut rng, m.limits());
    let qd = random_qd(&mut rng, m.limits());
    for frame in FRAMES {
        let t = m.terms(&q, &qd, frame);
        assert_eq!(t.pose, m.pose(&q, frame));
        assert_eq!(t.jacobian, m.jacobian(&q, frame));
        assert_eq!(t.mass, m.mass_matrix(&q));
        assert_eq!(t.coriolis, m.coriolis(&q, &qd));
        assert_eq!(t.gravity, m.gravity(&q));
    }
}

#[test]
fn limits_and_masses_come_from_the_urdf() {
    let m = model();
    assert_eq!(*m.limits(), JointLimits::panda());
    assert_eq!(m.joint_names()[3], "panda_joint4");
    assert_eq!(m.link_names()[7], "panda_link7");
    // Links 1..7 plus the hand (0.73 kg) and the two fingers (0.015 kg each) lumped onto link 7.
    let arm = 4.970684 + 0.646926 + 3.228604 + 3.587895 + 1.225946 + 1.666555 + 0.735522;
    assert!((m.moving_mass() - (arm + 0.73 + 0.03)).abs() < 1e-12);
}

#[test]
fn lumped_hand_changes_the_wrist_terms_only_as_a_load_should() {
    // Removing the hand and fingers' inertia changes M but not the kinematics.
    let zeroed = EMBEDDED_PANDA_URDF
        .replace(r#"<mass value="0.73"/>"#, r#"<mass value="0"/>"#)
        .replace(r#"<mass value="0.015"/>"#, r#"<mass value="0"/>"#);
    assert_ne!(zeroed, EMBEDDED_PANDA_URDF);
    let light = PandaModel::from_urdf_str(&zeroed, "test").expect("still a valid arm");
    let m = model();
    let q = JointVector::from([0.1, -0.4, 0.2, -2.0, 0.3, 1.6, 0.5]);
    assert_eq!(light.pose(&q, Frame::Tcp), m.pose(&q, Frame::Tcp));
    assert!((m.moving_mass() - light.moving_mass() - 0.76).abs() < 1e-12);
    // The wrist carries 0.76 kg more: its gravity torques grow.
    assert!(m.gravity(&q)[1].abs() > light.gravity(&q)[1].abs());
    assert!(m.mass_matrix(&q)[(6, 6)] > light.mass_matrix(&q)[(6, 6)]);
}

#[test]
fn flipped_joint_axis_is_the_same_arm_with_negated_coordinate() {
    // joint 3 with axis −z at angle −q3 is the same arm: exercises the axis alignment.
    let flipped = EMBEDDED_PANDA_URDF.replacen(
        r#"<origin rpy="1.5707963267948966 0 0" xyz="0 -0.316 0"/>
        <parent link="panda_link2"/>
        <child link="panda_link3"/>
        <axis xyz="0 0 1"/>"#,
        r#"<origin rpy="1.5707963267948966 0 0" xyz="0 -0.316 0"/>
        <parent link="panda_link2"/>
        <child link="panda_link3"/>
        <axis xyz="0 0 -1"/>"#,
        1,
    );
    assert_ne!(flipped, EMBEDDED_PANDA_URDF);
    let f = PandaModel::from_urdf_str(&flipped, "flipped").expect("valid");
    let m = model();
    let mut rng = SmallRng::seed_from_u64(13);
    let sign = JointVector::from([1.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0]);
    let d = MassMatrix::from_diagonal(&sign);
    for _ in 0..10 {
        let q = random_q(&mut rng, m.limits());
        let qd = random_qd(&mut rng, m.limits());
        let (qf, qdf) = (q.component_mul(&sign), qd.component_mul(&sign));
        let (dp, dr) = pose_error(&f.pose(&qf, Frame::Tcp), &m.pose(&q, Frame::Tcp));
        assert!(dp < 1e-12 && dr < 1e-12);
        assert!((f.mass_matrix(&qf) - d * m.mass_matrix(&q) * d).abs().max() < 1e-12);
        assert!(
            (f.gravity(&qf) - m.gravity(&q).component_mul(&sign))
                .abs()
                .max()
                < 1e-12
        );
        let cf = f.coriolis(&qf, &qdf);
        assert!((cf - m.coriolis(&q, &qd).component_mul(&sign)).abs().max() < 1e-12);
    }
}

#[test]
fn arm_only_urdf_without_the_hand_is_refused_by_name() {
    let text = include_str!("../../tests/data/panda_arm_only.urdf");
    match PandaModel::from_urdf_str(text, "arm_only") {
        Err(ModelError::MissingLink { link, .. }) => assert_eq!(link, "panda_hand"),
        other => panic!("expected MissingLink panda_hand, got {other:?}"),
    }
}

fn build(text: &str) -> Result<PandaModel, ModelError> {
    PandaModel::from_urdf_str(text, "bad.urdf")
}

fn replaced(from: &str, to: &str) -> String {
    assert!(
        EMBEDDED_PANDA_URDF.contains(from),
        "test pattern {from:?} not in the URDF"
    );
    EMBEDDED_PANDA_URDF.replacen(from, to, 1)
}

#[test]
fn garbage_is_a_parse_error_naming_the_source() {
    let err = build("this is not xml <robot").unwrap_err();
    assert!(matches!(err, ModelError::Urdf { .. }), "{err:?}");
    assert!(err.to_string().contains("bad.urdf"));
}

#[test]
fn truncated_urdfs_give_errors_not_panics() {
    let text = EMBEDDED_PANDA_URDF;
    let mut cut = 0;
    while cut < text.len() {
        if text.is_char_boundary(cut) {
            assert!(build(&text[..cut]).is_err(), "cut at {cut} accepted");
        }
        cut += 97;
    }
}

#[test]
fn malformed_urdf_names_the_line_and_the_element() {
    // A closing tag lost inside link 3 (line 76): "Elements not properly nested" before.
    let text = EMBEDDED_PANDA_URDF.replacen(
        "        </visual>\n        <collision>",
        "        <collision>",
        3,
    );
    let err = build(&text).unwrap_err().to_string();
    assert!(
        err.contains("line ") && err.contains("malformed XML"),
        "{err}"
    );
    assert!(err.contains("inside link `"), "{err}");
}

#[test]
fn an_element_urdf_rs_refuses_is_named_with_its_line() {
    let text =
        EMBEDDED_PANDA_URDF.replacen(r#"<mass value="3.228604"/>"#, r#"<mass value="heavy"/>"#, 1);
    assert_ne!(text, EMBEDDED_PANDA_URDF);
    let err = build(&text).unwrap_err().to_string();
    assert!(err.contains("line 76: link `panda_link3`"), "{err}");
}

#[test]
fn missing_joint_is_named() {
    let err = build(&EMBEDDED_PANDA_URDF.replace("panda_joint4", "elbow")).unwrap_err();
    match &err {
        ModelError::MissingJoint { joint, .. } => assert_eq!(joint, "panda_joint4"),
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("panda_joint4"));
}

#[test]
fn missing_base_link_is_named() {
    let err = build(&EMBEDDED_PANDA_URDF.replace("panda_link0", "base")).unwrap_err();
    match err {
        ModelError::MissingLink { link, .. } => assert_eq!(link, "panda_link0"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn undefined_link_referenced_by_a_joint_is_named() {
    let text = replaced(
        r#"<child link="panda_link5"/>"#,
        r#"<child link="panda_link55"/>"#,
    );
    match build(&text).unwrap_err() {
        ModelError::MissingLink { link, context, .. } => {
            assert_eq!(link, "panda_link55");
            assert!(context.contains("panda_joint5"));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn continuous_arm_joint_is_refused() {
    let text = replaced(
        r#"<joint name="panda_joint2" type="revolute">"#,
        r#"<joint name="panda_joint2" type="continuous">"#,
    );
    match build(&text).unwrap_err() {
        ModelError::WrongJointType { joint, found, .. } => {
            assert_eq!(joint, "panda_joint2");
            assert_eq!(found, "continuous");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn extra_revolute_joint_is_not_a_serial_chain() {
    let text = replaced(
        r#"<joint name="panda_finger_joint1" type="prismatic">"#,
        r#"<joint name="panda_finger_joint1" type="revolute">"#,
    );
    let err = build(&text).unwrap_err();
    assert!(matches!(err, ModelError::NotSerialChain { .. }), "{err:?}");
    assert!(err.to_string().contains("panda_finger_joint1"));
}

#[test]
fn misordered_chain_is_refused() {
    let text = replaced(
        r#"<parent link="panda_link3"/>
        <child link="panda_link4"/>"#,
        r#"<parent link="panda_link2"/>
        <child link="panda_link4"/>"#,
    );
    let err = build(&text).unwrap_err();
    assert!(matches!(err, ModelError::NotSerialChain { .. }), "{err:?}");
    assert!(err.to_string().contains("panda_joint4"), "{err}");
}

#[test]
fn negative_mass_is_refused_with_the_link() {
    let text = replaced(r#"<mass value="3.228604"/>"#, r#"<mass value="-3.2"/>"#);
    match build(&text).unwrap_err() {
        ModelError::BadInertial { link, message, .. } => {
            assert_eq!(link, "panda_link3");
            assert!(message.contains("-3.2"), "{message}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn non_finite_inertia_is_refused() {
    let text = replaced(r#"ixx="0.035549""#, r#"ixx="NaN""#);
    match build(&text).unwrap_err() {
        ModelError::BadInertial { link, message, .. } => {
            assert_eq!(link, "panda_link5");
            assert!(message.contains("ixx"), "{message}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn indefinite_inertia_is_refused() {
    let text = replaced(r#"ixx="0.001964""#, r#"ixx="-0.5""#);
    match build(&text).unwrap_err() {
        ModelError::BadInertial { link, .. } => assert_eq!(link, "panda_link6"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_limits_are_refused_with_the_joint() {
    let text = replaced(
        r#"<limit effort="87.0" lower="-3.0718" upper="-0.0698" velocity="2.175"/>"#,
        r#"<limit effort="87.0" lower="-0.0698" upper="-3.0718" velocity="2.175"/>"#,
    );
    match build(&text).unwrap_err() {
        ModelError::BadJoint { joint, .. } => assert_eq!(joint, "panda_joint4"),
        other => panic!("{other:?}"),
    }
    let text = replaced(
        r#"<limit effort="12.0" lower="-0.0175" upper="3.7525" velocity="2.61"/>"#,
        r#"<limit effort="0" lower="-0.0175" upper="3.7525" velocity="2.61"/>"#,
    );
    match build(&text).unwrap_err() {
        ModelError::BadJoint { joint, message, .. } => {
            assert_eq!(joint, "panda_joint6");
            assert!(message.contains("effort"));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn non_finite_origin_is_refused() {
    let text = replaced(r#"xyz="0 0 0.333""#, r#"xyz="0 0 inf""#);
    match build(&text).unwrap_err() {
        ModelError::BadJoint { joint, .. } => assert_eq!(joint, "panda_joint1"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn massless_wrist_is_a_singular_mass_matrix() {
    let zero_inertia = r#"ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0""#;
    let text = EMBEDDED_PANDA_URDF
        .replace(r#"<mass value="0.735522"/>"#, r#"<mass value="0"/>"#)
        .replace(
            r#"ixx="0.012516" ixy="-0.000428" ixz="-0.001196" iyy="0.010027" iyz="-0.000741" izz="0.004815""#,
            zero_inertia,
        )
        .replace(r#"<mass value="0.73"/>"#, r#"<mass value="0"/>"#)
        .replace(r#"ixx="0.001" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0017""#, zero_inertia)
        .replace(r#"<mass value="0.015"/>"#, r#"<mass value="0"/>"#)
        .replace(
            r#"ixx="2.3749999999999997e-06" ixy="0" ixz="0" iyy="2.3749999999999997e-06" iyz="0" izz="7.5e-07""#,
            zero_inertia,
        );
    let err = build(&text).unwrap_err();
    assert!(
        matches!(err, ModelError::SingularMassMatrix { .. }),
        "{err:?}"
    );
}

#[test]
fn world_link_above_the_base_is_ignored() {
    // Many URDFs fix panda_link0 to a "world" link; the base frame stays panda_link0.
    let text = replaced(
        r#"<link name="panda_link0">"#,
        r#"<link name="world"/>
    <joint name="world_joint" type="fixed">
        <origin rpy="0 0 1" xyz="1 2 3"/>
        <parent link="world"/>
        <child link="panda_link0"/>
    </joint>
    <link name="panda_link0">"#,
    );
    let w = build(&text).expect("valid");
    let q = JointVector::from([0.3, 0.2, -0.1, -1.5, 0.4, 1.2, -0.3]);
    assert_eq!(w.pose(&q, Frame::Tcp), model().pose(&q, Frame::Tcp));
}

mod properties {
    use proptest::prelude::*;

    use super::*;

    fn joint_vector(
        range: impl Strategy<Value = f64> + Clone,
    ) -> impl Strategy<Value = JointVector> {
        proptest::array::uniform7(range).prop_map(JointVector::from)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        #[test]
        fn no_evaluation_panics_on_any_input(
            q in joint_vector(proptest::num::f64::ANY),
            qd in joint_vector(proptest::num::f64::ANY),
        ) {
            let m = model();
            for frame in FRAMES {
                let _ = m.terms(&q, &qd, frame);
            }
            let _ = m.forward_dynamics(&q, &qd, &qd);
            let _ = m.inverse_dynamics(&q, &qd, &qd);
            let _ = (m.kinetic_energy(&q, &qd), m.potential_energy(&q));
        }

        #[test]
        fn forward_and_inverse_dynamics_round_trip_anywhere(
            q in joint_vector(-4.0..4.0f64),
            qd in joint_vector(-3.0..3.0f64),
            qdd in joint_vector(-20.0..20.0f64),
        ) {
            // Outside the joint limits too: the identities hold for any configuration.
            let m = model();
            let tau = m.inverse_dynamics(&q, &qd, &qdd);
            let back = m.forward_dynamics(&q, &qd, &tau);
            prop_assert!((back - qdd).abs().max() < 1e-7, "{back} vs {qdd}");
            let mm = m.mass_matrix(&q);
            prop_assert!(nalgebra::Cholesky::new(mm).is_some());
        }
    }
}
