//! `graspd model` as a user runs it: the JSON contract, its agreement with the
//! library and with Franka's DH table, and its error messages.

use std::f64::consts::FRAC_PI_2;
use std::process::{Command, Output};

use graspd::model::{DOF, EMBEDDED_PANDA_URDF, Frame, JointVector, PandaModel};
use nalgebra::{Isometry3, Quaternion, UnitQuaternion, Vector3};
use serde_json::Value;

fn graspd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(args)
        .output()
        .expect("run graspd")
}

fn json_of(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "graspd failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout.clone()).expect("utf-8 stdout");
    assert_eq!(
        text.trim().lines().count(),
        1,
        "one JSON object on one line: {text}"
    );
    serde_json::from_str(&text).expect("stdout is JSON")
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().expect("rows").iter().map(numbers).collect()
}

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

fn dh(q: &JointVector, frame: Frame) -> Isometry3<f64> {
    let hand = dh_flange(q) * Isometry3::rotation(Vector3::z() * -std::f64::consts::FRAC_PI_4);
    match frame {
        Frame::Flange => dh_flange(q),
        Frame::Hand => hand,
        Frame::Tcp => hand * Isometry3::translation(0.0, 0.0, 0.1034),
    }
}

const Q: &str = "0.1,-0.6,0.2,-2.1,0.3,1.7,0.6";
const QD: &str = "0.3,-0.2,0.4,0.5,-0.6,0.7,-0.8";

fn q_vec(text: &str) -> JointVector {
    let v: Vec<f64> = text
        .split(',')
        .map(|x| x.parse().expect("number"))
        .collect();
    JointVector::from_column_slice(&v)
}

/// JSON keeps ~17 significant digits; parsing may be off by an ulp.
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-14 * (1.0 + b.abs())
}

fn check_against_library(json: &Value, q: &JointVector, qd: &JointVector, frame: Frame) {
    let model = PandaModel::embedded().expect("model");
    let terms = model.terms(q, qd, frame);
    let obj = json.as_object().expect("object");
    let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "coriolis",
            "frame",
            "gravity",
            "jacobian",
            "mass_matrix",
            "position",
            "quaternion"
        ]
    );
    assert_eq!(json["frame"], frame.as_str());

    let position = numbers(&json["position"]);
    assert_eq!(position.len(), 3);
    let p = Vector3::new(position[0], position[1], position[2]);
    assert!((p - terms.pose.translation.vector).norm() < 1e-12);
    let expected = dh(q, frame);
    assert!(
        (p - expected.translation.vector).norm() < 1e-12,
        "{p} vs DH"
    );

    let quat = numbers(&json["quaternion"]);
    assert_eq!(quat.len(), 4);
    assert!(quat[3] >= 0.0, "w must be non-negative: {quat:?}");
    let rot = UnitQuaternion::from_quaternion(Quaternion::new(quat[3], quat[0], quat[1], quat[2]));
    assert!(rot.angle_to(&expected.rotation) < 1e-9);
    assert!(rot.angle_to(&terms.pose.rotation) < 1e-12);

    let jac = matrix(&json["jacobian"]);
    assert_eq!(jac.len(), 6);
    let mass = matrix(&json["mass_matrix"]);
    assert_eq!(mass.len(), 7);
    for (r, row) in jac.iter().enumerate() {
        assert_eq!(row.len(), DOF);
        for (c, x) in row.iter().enumerate() {
            assert!(close(*x, terms.jacobian[(r, c)]), "jacobian ({r},{c})");
        }
    }
    for (r, row) in mass.iter().enumerate() {
        assert_eq!(row.len(), DOF);
        for (c, x) in row.iter().enumerate() {
            assert!(close(*x, terms.mass[(r, c)]), "mass_matrix ({r},{c})");
        }
    }
    let coriolis = numbers(&json["coriolis"]);
    let gravity = numbers(&json["gravity"]);
    assert_eq!(coriolis.len(), DOF);
    assert_eq!(gravity.len(), DOF);
    for j in 0..DOF {
        assert!(close(coriolis[j], terms.coriolis[j]), "coriolis {j}");
        assert!(close(gravity[j], terms.gravity[j]), "gravity {j}");
    }
}

#[test]
fn prints_the_terms_for_every_frame() {
    for frame in [Frame::Flange, Frame::Hand, Frame::Tcp] {
        let json = json_of(&graspd(&[
            "model",
            "--q",
            Q,
            "--qd",
            QD,
            "--frame",
            frame.as_str(),
        ]));
        check_against_library(&json, &q_vec(Q), &q_vec(QD), frame);
    }
}

#[test]
fn defaults_are_tcp_and_zero_velocity() {
    let json = json_of(&graspd(&["model", "--q", Q]));
    assert_eq!(json["frame"], "tcp");
    check_against_library(&json, &q_vec(Q), &JointVector::zeros(), Frame::Tcp);
    assert!(numbers(&json["coriolis"]).iter().all(|c| *c == 0.0));
}

#[test]
fn quaternion_w_is_non_negative_where_the_raw_one_is_not() {
    // Joint 1 near +π turns the tcp so that its quaternion's sign matters; try a sweep.
    for q1 in [-2.8, -1.5, 0.0, 1.5, 2.8] {
        let q = format!("{q1},0,0,-1.5,0,1.5,2.8");
        let json = json_of(&graspd(&["model", "--q", &q, "--frame", "flange"]));
        assert!(numbers(&json["quaternion"])[3] >= 0.0, "{q}");
        check_against_library(&json, &q_vec(&q), &JointVector::zeros(), Frame::Flange);
    }
}

#[test]
fn another_urdf_is_evaluated_with_urdf() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("heavy_hand.urdf");
    std::fs::write(
        &path,
        EMBEDDED_PANDA_URDF.replace(r#"<mass value="0.73"/>"#, r#"<mass value="1.73"/>"#),
    )
    .expect("write");
    let path = path.to_str().expect("utf-8 path");
    let heavy = json_of(&graspd(&["model", "--q", Q, "--urdf", path]));
    let normal = json_of(&graspd(&["model", "--q", Q]));
    assert_eq!(heavy["position"], normal["position"]);
    assert_ne!(heavy["gravity"], normal["gravity"]);
    let model = PandaModel::from_urdf_file(std::path::Path::new(path)).expect("model");
    let g = model.gravity(&q_vec(Q));
    for (j, x) in numbers(&heavy["gravity"]).iter().enumerate() {
        assert!(close(*x, g[j]), "gravity {j}");
    }
}

fn error_of(args: &[&str]) -> String {
    let out = graspd(args);
    assert_eq!(
        out.status.code(),
        Some(1),
        "args {args:?} must fail with status 1"
    );
    assert!(out.stdout.is_empty(), "no JSON on error");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn wrong_count_is_an_error() {
    let err = error_of(&["model", "--q", "0,0,0,-1,0,1"]);
    assert!(
        err.contains("--q") && err.contains("expects 7") && err.contains("got 6"),
        "{err}"
    );
    let err = error_of(&["model", "--q", Q, "--qd", "0,0,0,0,0,0,0,0"]);
    assert!(err.contains("--qd") && err.contains("got 8"), "{err}");
}

#[test]
fn non_numeric_and_nan_are_errors() {
    let err = error_of(&["model", "--q", "0,0,zero,-1,0,1,0"]);
    assert!(
        err.contains("value 3") && err.contains("not a number"),
        "{err}"
    );
    let err = error_of(&["model", "--q", "0,0,0,-1,0,NaN,0"]);
    assert!(
        err.contains("value 6") && err.contains("not finite"),
        "{err}"
    );
    let err = error_of(&["model", "--q", Q, "--qd", "0,inf,0,0,0,0,0"]);
    assert!(err.contains("--qd") && err.contains("value 2"), "{err}");
}

#[test]
fn outside_the_limits_is_an_error_naming_joint_and_limit() {
    // q4 must be in [-3.0718, -0.0698]: 0 is outside.
    let err = error_of(&["model", "--q", "0,0,0,0,0,1,0"]);
    assert!(
        err.contains("joint 4") && err.contains("panda_joint4"),
        "{err}"
    );
    assert!(err.contains("-3.0718") && err.contains("-0.0698"), "{err}");
    let err = error_of(&["model", "--q", Q, "--qd", "0,0,0,0,3,0,0"]);
    assert!(err.contains("joint 5") && err.contains("2.61"), "{err}");
}

#[test]
fn unknown_frame_is_an_error() {
    let err = error_of(&["model", "--q", Q, "--frame", "gripper"]);
    assert!(
        err.contains("gripper") && err.contains("flange, hand or tcp"),
        "{err}"
    );
}

#[test]
fn unreadable_or_unsuitable_urdf_is_an_error() {
    let err = error_of(&["model", "--q", Q, "--urdf", "/nonexistent/panda.urdf"]);
    assert!(err.contains("/nonexistent/panda.urdf"), "{err}");
    let arm_only = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/panda_arm_only.urdf"
    );
    let err = error_of(&["model", "--q", Q, "--urdf", arm_only]);
    assert!(
        err.contains("panda_hand") && err.contains("panda_arm_only.urdf"),
        "{err}"
    );
}
