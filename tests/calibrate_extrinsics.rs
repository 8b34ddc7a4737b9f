//! `graspd calibrate render-extrinsics` and `graspd calibrate extrinsics` as a user runs
//! them: render a sim data set with known camera pose, calibrate from a config whose
//! camera pose is wrong, compare with the truth; and the errors for bad input.

mod cli_support;

use cli_support::{SIM, graspd, path_arg};

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use graspd::config::Config;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde_json::Value;

/// A rendered data set of one sim camera, made once per test binary.
struct DataSet {
    _dir: tempfile::TempDir,
    images: PathBuf,
    /// The sim config with this camera's pose moved 8 cm and turned 5°: the calibration
    /// must not read the answer from the config.
    wrong_config: PathBuf,
}

fn render(camera: &str, poses: usize, seed: u64) -> DataSet {
    let dir = tempfile::tempdir().expect("temp dir");
    let images = dir.path().join("images");
    let (ok, out, err) = graspd(&[
        "calibrate",
        "render-extrinsics",
        "--config",
        SIM,
        "--camera",
        camera,
        "--poses",
        &poses.to_string(),
        "--seed",
        &seed.to_string(),
        "--out",
        path_arg(&images),
    ]);
    assert!(ok, "render-extrinsics failed: {err}");
    let summary: Value = serde_json::from_str(out.trim()).expect("JSON summary");
    assert_eq!(summary["poses"], poses);
    let mut config = Config::load(SIM.as_ref()).expect("sim config");
    let cam = config
        .cameras
        .iter_mut()
        .find(|c| c.name == camera)
        .expect("camera");
    cam.position[0] += 0.05;
    cam.position[2] -= 0.06;
    let [x, y, z, w] = cam.orientation;
    let q = UnitQuaternion::from_euler_angles(0.05, -0.06, 0.03)
        * UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
    cam.orientation = [q.i, q.j, q.k, q.w];
    let wrong_config = dir.path().join("wrong.toml");
    std::fs::write(&wrong_config, config.to_toml_string()).expect("write config");
    DataSet {
        _dir: dir,
        images,
        wrong_config,
    }
}

fn top_data() -> &'static DataSet {
    static DATA: OnceLock<DataSet> = OnceLock::new();
    DATA.get_or_init(|| render("top", 12, 3))
}

fn calibrate(
    data: &DataSet,
    camera: &str,
    poses: &Path,
    out: Option<&Path>,
) -> (bool, String, String) {
    let mut args = vec![
        "calibrate",
        "extrinsics",
        "--config",
        path_arg(&data.wrong_config),
        "--camera",
        camera,
        "--images",
        path_arg(&data.images),
        "--poses",
        path_arg(poses),
    ];
    if let Some(o) = out {
        args.extend(["--out", path_arg(o)]);
    }
    graspd(&args)
}

fn vector(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn quaternion(v: &Value) -> UnitQuaternion<f64> {
    let q = vector(v);
    UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
}

fn check_recovers(camera: &str, data: &DataSet) {
    let out_toml = data.images.with_file_name(format!("{camera}.toml"));
    let (ok, out, err) = calibrate(
        data,
        camera,
        &data.images.join("POSES.csv"),
        Some(&out_toml),
    );
    assert!(ok, "calibrate extrinsics failed: {err}");
    let got: Value = serde_json::from_str(out.trim()).expect("JSON summary");
    let truth: Value = serde_json::from_str(
        &std::fs::read_to_string(data.images.join("truth.json")).expect("truth.json"),
    )
    .expect("truth JSON");
    assert_eq!(got["camera"], camera);
    assert_eq!(got["poses_used"], 12, "{got}");
    let position_error = (Vector3::from_vec(vector(&got["position"]))
        - Vector3::from_vec(vector(&truth["position"])))
    .norm();
    let rotation_error = quaternion(&got["orientation"])
        .angle_to(&quaternion(&truth["orientation"]))
        .to_degrees();
    eprintln!(
        "camera {camera}: position error {:.3} mm, orientation error {:.4}°, RMS {:.3} px",
        position_error * 1e3,
        rotation_error,
        got["rms_px"]
    );
    assert!(position_error < 0.002, "{camera}: {position_error} m");
    assert!(rotation_error < 0.2, "{camera}: {rotation_error}°");
    let rms = got["rms_px"].as_f64().expect("rms");
    assert!(rms > 0.0 && rms < 0.5, "{rms}");
    // The board offset: the 8x6 board looks the same after a half turn, so the offset is
    // the true one or the true one turned by 180° about the board normal at its centre
    // (the board frame then starts at the opposite corner, 7 × 5 squares away).
    assert_eq!(got["board_offset_half_turn_ambiguous"], true);
    let true_mount = Vector3::from_vec(vector(&truth["board_offset"]["position"]));
    let true_rotation = quaternion(&truth["board_offset"]["orientation"]);
    let far_corner = true_mount + true_rotation * Vector3::new(7.0 * 0.0245, 5.0 * 0.0245, 0.0);
    let got_mount = Vector3::from_vec(vector(&got["board_offset"]["position"]));
    let board_error = (got_mount - true_mount)
        .norm()
        .min((got_mount - far_corner).norm());
    assert!(
        board_error < 0.002,
        "board offset error {board_error} m: {got}"
    );
    // The fragment is a valid [[cameras]] entry with the calibrated pose and the
    // config's intrinsics.
    let text = std::fs::read_to_string(&out_toml).expect("fragment");
    assert!(
        text.contains("[[cameras]]") && text.contains("# Board "),
        "{text}"
    );
    let config = Config::from_toml_str(&text, "fragment").expect("fragment is a valid config");
    assert_eq!(config.cameras.len(), 1);
    let entry = &config.cameras[0];
    let sim = Config::load(SIM.as_ref()).expect("sim config");
    let original = sim
        .cameras
        .iter()
        .find(|c| c.name == camera)
        .expect("camera");
    assert_eq!(entry.name, camera);
    assert_eq!(
        (entry.fx, entry.fy, entry.cx, entry.cy),
        (original.fx, original.fy, original.cx, original.cy)
    );
    assert_eq!(entry.distortion, original.distortion);
    assert_eq!(entry.position.to_vec(), vector(&got["position"]));
}

#[test]
fn recovers_the_top_camera_pose_from_sim_renders() {
    check_recovers("top", top_data());
}

#[test]
fn recovers_the_side_camera_pose_from_sim_renders() {
    check_recovers("side", &render("side", 12, 5));
}

fn bad_poses(data: &DataSet, name: &str, rows: &str) -> (bool, String) {
    let file = data.images.with_file_name(name);
    std::fs::write(&file, format!("image,q1,q2,q3,q4,q5,q6,q7\n{rows}")).expect("write");
    let (ok, _, err) = calibrate(data, "top", &file, None);
    (ok, err)
}

/// The first `n` rows of the rendered POSES.csv.
fn rows(data: &DataSet, n: usize) -> Vec<String> {
    std::fs::read_to_string(data.images.join("POSES.csv"))
        .expect("POSES.csv")
        .lines()
        .skip(1)
        .take(n)
        .map(str::to_string)
        .collect()
}

#[test]
fn a_row_with_the_wrong_column_count_is_named() {
    let data = top_data();
    let mut r = rows(data, 4);
    r[2] = r[2].rsplit_once(',').expect("columns").0.to_string();
    let (ok, err) = bad_poses(data, "short.csv", &(r.join("\n") + "\n"));
    assert!(!ok);
    assert!(
        err.contains("short.csv:4:") && err.contains("7 columns"),
        "{err}"
    );
}

#[test]
fn a_nan_joint_angle_is_named() {
    let data = top_data();
    let mut r = rows(data, 4);
    let mut cols: Vec<&str> = r[1].split(',').collect();
    cols[3] = "NaN";
    r[1] = cols.join(",");
    let (ok, err) = bad_poses(data, "nan.csv", &(r.join("\n") + "\n"));
    assert!(!ok);
    assert!(err.contains("nan.csv:3:") && err.contains("q3"), "{err}");
}

#[test]
fn a_missing_image_is_named() {
    let data = top_data();
    let mut r = rows(data, 4);
    r[3] = r[3].replacen("pose_03.png", "pose_99.png", 1);
    let (ok, err) = bad_poses(data, "missing.csv", &(r.join("\n") + "\n"));
    assert!(!ok);
    assert!(
        err.contains("missing.csv:5:") && err.contains("pose_99.png"),
        "{err}"
    );
}

#[test]
fn too_few_usable_poses_are_refused() {
    let data = top_data();
    // Two rows with a board, and one whose image holds none (a blank image).
    let blank = data.images.join("blank.png");
    let (w, h) = (640u32, 480u32);
    graspd::vision::image_io::write_image(&blank, w, h, &vec![120u8; (w * h * 3) as usize])
        .expect("write blank");
    let mut r = rows(data, 2);
    let q = r[0].split_once(',').expect("columns").1.to_string();
    r.push(format!("blank.png,{q}"));
    let (ok, err) = bad_poses(data, "few.csv", &(r.join("\n") + "\n"));
    assert!(!ok);
    assert!(err.contains("skipping `blank.png`"), "{err}");
    assert!(
        err.contains("2 usable arm poses") && err.contains("at least 3"),
        "{err}"
    );
}

#[test]
fn poses_that_only_translate_are_refused_with_advice() {
    let data = top_data();
    // The same joint angles for four different images: no rotation between poses.
    let r = rows(data, 4);
    let q = r[0].split_once(',').expect("columns").1.to_string();
    let same: Vec<String> = (0..4).map(|i| format!("pose_{i:02}.png,{q}")).collect();
    let (ok, err) = bad_poses(data, "same.csv", &(same.join("\n") + "\n"));
    assert!(!ok);
    assert!(err.contains("differ by less than"), "{err}");
}
