//! `graspd render` and `graspd detect` as a user runs them (HSV backend: no ONNX
//! Runtime needed), and the detector's named errors on bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

const SIM: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/sim.toml");

fn graspd(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("run graspd");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The sim config with `from` replaced by `to` (must occur).
fn variant(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(SIM).expect("read sim config");
    assert!(text.contains(from), "sim config lacks `{from}`");
    let p = dir.join(name);
    std::fs::write(&p, text.replacen(from, to, 1)).expect("write");
    p
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn render_then_detect_with_hsv_prints_json_lines_and_annotates() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("frames");
    let (ok, stdout, err) = graspd(&["render", "--config", SIM, "--out", s(&out)]);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("top.png") && stdout.contains("side.png"),
        "{stdout}"
    );
    let hsv = variant(
        dir.path(),
        "hsv.toml",
        "backend = \"yolo\"",
        "backend = \"hsv\"",
    );
    let ann = dir.path().join("annotated");
    let top = out.join("top.png");
    let side = out.join("side.png");
    let (ok, stdout, err) = graspd(&[
        "detect",
        "--config",
        s(&hsv),
        s(&top),
        s(&side),
        "--annotate",
        s(&ann),
    ]);
    assert!(ok, "{err}");
    let mut seen = std::collections::BTreeSet::new();
    for line in stdout.lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("a JSON line");
        let b = v["box"].as_array().expect("box");
        assert_eq!(b.len(), 4);
        let b: Vec<f64> = b.iter().map(|x| x.as_f64().expect("number")).collect();
        assert!(b[2] > b[0] && b[3] > b[1], "{line}");
        let score = v["score"].as_f64().expect("score");
        assert!((0.0..=1.0).contains(&score));
        seen.insert((
            v["image"].as_str().expect("image").ends_with("top.png"),
            v["class"].as_str().expect("class").to_string(),
        ));
    }
    // The demo scene: orange, bottle and bowl, all three seen from the top.
    for class in ["orange", "bottle", "bowl"] {
        assert!(
            seen.contains(&(true, class.to_string())),
            "{class} missing: {stdout}"
        );
    }
    assert!(ann.join("top.png").is_file() && ann.join("side.png").is_file());
}

#[test]
fn a_corrupt_image_is_named_and_the_others_still_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("frames");
    let (ok, _, err) = graspd(&["render", "--config", SIM, "--out", s(&out)]);
    assert!(ok, "{err}");
    let bad = dir.path().join("broken.png");
    std::fs::write(&bad, b"\x89PNG\r\n\x1a\n garbage").expect("write");
    let hsv = variant(
        dir.path(),
        "hsv.toml",
        "backend = \"yolo\"",
        "backend = \"hsv\"",
    );
    let top = out.join("top.png");
    let (ok, stdout, err) = graspd(&["detect", "--config", s(&hsv), s(&bad), s(&top)]);
    assert!(!ok);
    assert!(err.contains("broken.png"), "{err}");
    assert!(err.contains("1 of 2 images failed"), "{err}");
    assert!(
        stdout.contains("orange"),
        "the good image still ran: {stdout}"
    );
}

#[test]
fn a_missing_model_is_a_named_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cfg = variant(
        dir.path(),
        "nomodel.toml",
        "model = \"models/sim_detector.onnx\"",
        "model = \"models/nothing_here.onnx\"",
    );
    let img = dir.path().join("x.ppm");
    std::fs::write(&img, b"P6\n2 2\n255\n000000000000").expect("write");
    let (ok, _, err) = graspd(&["detect", "--config", s(&cfg), s(&img)]);
    assert!(!ok);
    assert!(
        err.contains("nothing_here.onnx") && err.contains("detector.yolo.model"),
        "{err}"
    );
}

#[test]
fn render_writes_a_labelled_data_set() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("ds");
    let (ok, _, err) = graspd(&[
        "render",
        "--config",
        SIM,
        "--out",
        s(&out),
        "--count",
        "2",
        "--format",
        "ppm",
        "--letterbox",
        "320",
    ]);
    assert!(ok, "{err}");
    for cam in ["top", "side"] {
        let img = std::fs::read(out.join(format!("images/000001_{cam}.ppm"))).expect("image");
        assert!(img.starts_with(b"P6\n320 320\n255\n"));
        let labels =
            std::fs::read_to_string(out.join(format!("labels/000001_{cam}.txt"))).expect("labels");
        for line in labels.lines() {
            let v: Vec<f64> = line
                .split(' ')
                .map(|x| x.parse().expect("number"))
                .collect();
            assert_eq!(v.len(), 6, "{line}");
            assert!((0.0..3.0).contains(&v[0]));
            // Letterboxed 640×480 → content rows 40..280 of 320.
            assert!(v[2] > 40.0 / 320.0 && v[2] < 280.0 / 320.0, "{line}");
        }
    }
}
