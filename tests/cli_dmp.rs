//! `graspd dmp` end to end: learn from a demonstration file, write a rollout, print
//! the JSON summary; and every way the command refuses bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

use graspd::motion::Demonstration;
use graspd::motion::synthetic::{DemoShape, min_jerk_demo};

struct Run {
    ok: bool,
    stdout: String,
    stderr: String,
}

fn graspd(args: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(args)
        .output()
        .expect("the graspd binary runs");
    Run {
        ok: out.status.success(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// A temp dir with the synthetic demo (10 cm, 45°, 2 s at 1 kHz) as `demo.csv`.
fn setup() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("demo.csv");
    min_jerk_demo(&DemoShape::default()).save(&demo).unwrap();
    (dir, demo)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn summary(run: &Run) -> serde_json::Map<String, serde_json::Value> {
    assert!(run.ok, "graspd failed: {}", run.stderr);
    let lines: Vec<&str> = run.stdout.lines().collect();
    assert_eq!(lines.len(), 1, "one line of JSON: {}", run.stdout);
    match serde_json::from_str(lines[0]).unwrap() {
        serde_json::Value::Object(m) => m,
        other => panic!("not an object: {other}"),
    }
}

fn num(m: &serde_json::Map<String, serde_json::Value>, key: &str) -> f64 {
    m.get(key)
        .and_then(|v| v.as_f64())
        .unwrap_or_else(|| panic!("no {key} in {m:?}"))
}

fn pose_arg(p: &graspd::motion::Pose) -> String {
    let q = p.orientation.quaternion();
    format!(
        "{},{},{},{},{},{},{}",
        p.position.x, p.position.y, p.position.z, q.i, q.j, q.k, q.w
    )
}

#[test]
fn reproduces_the_demo_with_its_own_start_and_goal() {
    let (dir, demo) = setup();
    let out = dir.path().join("out.csv");
    let plot = dir.path().join("plot.svg");
    let run = graspd(&[
        "dmp",
        "--demo",
        s(&demo),
        "--out",
        s(&out),
        "--plot",
        s(&plot),
    ]);
    let m = summary(&run);
    let keys: Vec<&str> = m.keys().map(String::as_str).collect();
    assert_eq!(keys.len(), 4, "{keys:?}");
    assert_eq!(num(&m, "samples"), 2001.0);
    assert_eq!(num(&m, "duration_s"), 2.0);
    assert!(num(&m, "rmse_to_demo_m") < 1e-3, "{m:?}");
    assert!(num(&m, "goal_error_m") < 5e-4, "{m:?}");
    // The JSON keys in the contract's order.
    let line = run.stdout.trim();
    let at = |k: &str| line.find(k).unwrap();
    assert!(at("samples") < at("duration_s") && at("duration_s") < at("goal_error_m"));
    assert!(at("goal_error_m") < at("rmse_to_demo_m"));
    assert!(run.stderr.contains("rmse to demo"), "{}", run.stderr);

    // The output is in the demonstration layout and loads as one.
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.lines().any(|l| l == "t,x,y,z,qx,qy,qz,qw"));
    let rollout = Demonstration::load(&out).unwrap();
    let original = Demonstration::load(&demo).unwrap();
    assert_eq!(rollout.samples().len(), 2001);
    let worst = rollout
        .samples()
        .iter()
        .zip(original.samples())
        .map(|(a, b)| (a.pose.position - b.pose.position).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "{worst} m");
    let worst_q = rollout
        .samples()
        .iter()
        .zip(original.samples())
        .map(|(a, b)| a.pose.orientation.angle_to(&b.pose.orientation))
        .fold(0.0, f64::max);
    assert!(worst_q < 1e-2, "{worst_q} rad");

    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("polyline") && svg.contains("qw"));
}

#[test]
fn difference_mode_moves_the_demo_to_the_start() {
    let (dir, demo) = setup();
    let out = dir.path().join("out.csv");
    let original = Demonstration::load(&demo).unwrap();
    let mut start = original.start();
    start.position += nalgebra::Vector3::new(-0.1, 0.15, 0.05);
    let start_arg = pose_arg(&start);
    let run = graspd(&[
        "dmp",
        "--demo",
        s(&demo),
        "--out",
        s(&out),
        "--start",
        &start_arg,
        "--difference",
    ]);
    let m = summary(&run);
    assert!(!m.contains_key("rmse_to_demo_m"), "{m:?}");
    assert!(num(&m, "goal_error_m") < 5e-4);
    let rollout = Demonstration::load(&out).unwrap();
    let offset = start.position - original.start().position;
    let worst = rollout
        .samples()
        .iter()
        .zip(original.samples())
        .map(|(a, b)| (a.pose.position - (b.pose.position + offset)).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "{worst} m");
}

#[test]
fn explicit_goal_duration_and_dt() {
    let (dir, demo) = setup();
    let out = dir.path().join("out.csv");
    let run = graspd(&[
        "dmp",
        "--demo",
        s(&demo),
        "--out",
        s(&out),
        "--goal",
        "0.55,-0.05,0.25,0.7071068,0.7071068,0,0",
        "--duration",
        "3",
        "--dt",
        "0.01",
    ]);
    let m = summary(&run);
    assert_eq!(num(&m, "samples"), 301.0);
    assert_eq!(num(&m, "duration_s"), 3.0);
    assert!(num(&m, "goal_error_m") < 5e-4);
    assert!(!m.contains_key("rmse_to_demo_m"));
    let rollout = Demonstration::load(&out).unwrap();
    let end = rollout.end().position;
    assert!(
        (end - nalgebra::Vector3::new(0.55, -0.05, 0.25)).norm() < 5e-4,
        "{end}"
    );
}

#[test]
fn twice_the_duration_keeps_the_path() {
    let (dir, demo) = setup();
    let out = dir.path().join("out.csv");
    let m = summary(&graspd(&[
        "dmp",
        "--demo",
        s(&demo),
        "--out",
        s(&out),
        "--duration",
        "4",
    ]));
    assert_eq!(num(&m, "samples"), 4001.0);
    assert!(num(&m, "rmse_to_demo_m") < 1e-3, "{m:?}");
    let slow = Demonstration::load(&out).unwrap();
    let original = Demonstration::load(&demo).unwrap();
    let worst = original
        .samples()
        .iter()
        .enumerate()
        .map(|(k, d)| (slow.samples()[2 * k].pose.position - d.pose.position).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "{worst} m");
}

#[test]
fn config_sets_the_dmp_parameters() {
    let (dir, demo) = setup();
    let out = dir.path().join("out.csv");
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, "[motion]\nkernels = 50\n").unwrap();
    let run = graspd(&[
        "dmp",
        "--demo",
        s(&demo),
        "--out",
        s(&out),
        "--config",
        s(&cfg),
    ]);
    summary(&run);
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.contains("# dmp: kernels 50, alpha 60"),
        "{}",
        &text[..300]
    );

    std::fs::write(&cfg, "[motion]\nalpha = 60.0\nkernels = 0\n").unwrap();
    let run = graspd(&[
        "dmp",
        "--demo",
        s(&demo),
        "--out",
        s(&out),
        "--config",
        s(&cfg),
    ]);
    assert!(!run.ok);
    assert!(
        run.stderr.contains("c.toml:3") && run.stderr.contains("motion.kernels"),
        "{}",
        run.stderr
    );
}

/// The demo file with data row `row` (1-based) replaced.
fn demo_with_row(dir: &Path, row: usize, new: &str) -> PathBuf {
    let mut text = String::from("# robot: test\nt,x,y,z,qx,qy,qz,qw\n");
    for k in 0..20 {
        if k + 1 == row {
            text.push_str(new);
        } else {
            text.push_str(&format!(
                "{},{},0.0,0.3,1.0,0.0,0.0,0.0",
                k as f64 * 0.01,
                0.4 + k as f64 * 1e-3
            ));
        }
        text.push('\n');
    }
    let path = dir.join(format!("bad{row}.csv"));
    std::fs::write(&path, text).unwrap();
    path
}

fn refused(args: &[&str]) -> String {
    let run = graspd(args);
    assert!(!run.ok, "should fail: {args:?}\n{}", run.stdout);
    assert!(
        run.stdout.is_empty(),
        "no summary on failure: {}",
        run.stdout
    );
    run.stderr
}

#[test]
fn bad_demo_files_are_refused_with_file_and_row() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.csv");
    let cases = [
        (
            4,
            "0.02,0.4,0.0,0.3,1.0,0.0,0.0,0.0",
            "time 0.02 s is not after",
        ),
        (6, "0.05,NaN,0.0,0.3,1.0,0.0,0.0,0.0", "column `x` is NaN"),
        (
            8,
            "0.07,0.4,0.0,0.3,0.9,0.0,0.0,0.0",
            "quaternion norm is 0.9",
        ),
        (9, "0.3,0.4,0.0,0.3,1.0,0.0,0.0,0.0", "gaps over 0.1 s"),
    ];
    for (row, line, message) in cases {
        let demo = demo_with_row(dir.path(), row, line);
        let err = refused(&["dmp", "--demo", s(&demo), "--out", s(&out)]);
        let file_line = format!("{}:{}: row {row}:", s(&demo), row + 2);
        assert!(err.contains(&file_line), "{err}\nwanted {file_line}");
        assert!(err.contains(message), "{err}\nwanted {message}");
    }
    let few = dir.path().join("few.csv");
    std::fs::write(
        &few,
        "t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\n0.01,0,0,0,0,0,0,1\n",
    )
    .unwrap();
    let err = refused(&["dmp", "--demo", s(&few), "--out", s(&out)]);
    assert!(
        err.contains("few.csv") && err.contains("2 samples") && err.contains("at least 10"),
        "{err}"
    );
    let err = refused(&["dmp", "--demo", "/nonexistent/demo.csv", "--out", s(&out)]);
    assert!(err.contains("/nonexistent/demo.csv"), "{err}");
    assert!(!out.exists(), "nothing written for a refused demo");
}

#[test]
fn bad_arguments_are_refused() {
    let (dir, demo) = setup();
    let out = dir.path().join("out.csv");
    let d = s(&demo);
    let o = s(&out);
    let err = refused(&["dmp", "--demo", d, "--out", o, "--difference"]);
    assert!(err.contains("--difference needs --start"), "{err}");
    let start = "0.4,0,0.3,1,0,0,0";
    let err = refused(&[
        "dmp",
        "--demo",
        d,
        "--out",
        o,
        "--start",
        start,
        "--difference",
        "--goal",
        start,
    ]);
    assert!(err.contains("exclude each other"), "{err}");
    let err = refused(&["dmp", "--demo", d, "--out", o, "--start", "0.4,0,0.3,1,0,0"]);
    assert!(err.contains("--start") && err.contains("6 values"), "{err}");
    let err = refused(&[
        "dmp",
        "--demo",
        d,
        "--out",
        o,
        "--goal",
        "0.4,0,0.3,1,1,0,0",
    ]);
    assert!(err.contains("--goal") && err.contains("norm"), "{err}");
    let err = refused(&[
        "dmp",
        "--demo",
        d,
        "--out",
        o,
        "--goal",
        "0.4,x,0.3,1,0,0,0",
    ]);
    assert!(err.contains("Y is `x`"), "{err}");
    let err = refused(&[
        "dmp",
        "--demo",
        d,
        "--out",
        o,
        "--start",
        "nan,0,0.3,1,0,0,0",
    ]);
    assert!(err.contains("finite"), "{err}");
    let err = refused(&["dmp", "--demo", d, "--out", o, "--dt", "0"]);
    assert!(err.contains("dt is 0"), "{err}");
    let err = refused(&["dmp", "--demo", d, "--out", o, "--duration", "-2"]);
    assert!(err.contains("duration is -2"), "{err}");
    let err = refused(&["dmp", "--demo", d, "--out", "/nonexistent/dir/out.csv"]);
    assert!(err.contains("/nonexistent/dir/out.csv"), "{err}");
}
