//! `graspd track-gen` → `graspd track` → `--compare`, and bad inputs, as a user runs them.

use std::path::Path;
use std::process::{Command, Output};

fn graspd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(args)
        .output()
        .expect("run graspd")
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn fails(out: &Output) -> String {
    assert!(
        !out.status.success(),
        "succeeded: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

#[test]
fn generate_track_and_compare() {
    let dir = tempfile::tempdir().unwrap();
    let track = dir.path().join("belt.csv");
    ok(&graspd(&[
        "track-gen",
        "--speed",
        "0.1",
        "--duration",
        "6",
        "--seed",
        "4",
        "--out",
        s(&track),
    ]));
    let text = std::fs::read_to_string(&track).unwrap();
    assert!(text.starts_with("t,x,y,true_x,true_y\n"), "{}", &text[..40]);
    let rows = text.lines().count() - 1;
    assert!(
        (160..=181).contains(&rows),
        "{rows} rows for 6 s at 30 FPS with drops"
    );

    // Same seed, same file; another seed, another file.
    let again = dir.path().join("again.csv");
    ok(&graspd(&[
        "track-gen",
        "--speed",
        "0.1",
        "--duration",
        "6",
        "--seed",
        "4",
        "--out",
        s(&again),
    ]));
    assert_eq!(std::fs::read(&again).unwrap(), text.as_bytes());

    // One filter.
    let out = dir.path().join("pf.csv");
    let plot = dir.path().join("pf.svg");
    ok(&graspd(&[
        "track",
        "--input",
        s(&track),
        "--filter",
        "pf",
        "--horizon",
        "1",
        "--particles",
        "2048",
        "--seed",
        "3",
        "--out",
        s(&out),
        "--plot",
        s(&plot),
    ]));
    let result = std::fs::read_to_string(&out).unwrap();
    let mut lines = result.lines();
    assert_eq!(lines.next(), Some("t,x,y,pred_x,pred_y"));
    let last: Vec<f64> = result
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    // At the end the object is at x = 0.3 + 0.1·3 + 0.03 (surge), y = 0.43 (drift).
    assert!(
        (last[1] - 0.63).abs() < 0.02 && (last[2] - 0.43).abs() < 0.02,
        "{last:?}"
    );
    assert!(
        (last[3] - 0.73).abs() < 0.05,
        "prediction 1 s ahead: {last:?}"
    );
    assert_eq!(result.lines().count() - 1, rows);
    assert!(std::fs::read_to_string(&plot).unwrap().contains("<svg"));

    // Every filter, table + JSON.
    let json_path = dir.path().join("cmp.json");
    let cmp_plot = dir.path().join("cmp.svg");
    let stdout = ok(&graspd(&[
        "track",
        "--input",
        s(&track),
        "--compare",
        "--horizon",
        "1",
        "--particles",
        "2048",
        "--out",
        s(&json_path),
        "--plot",
        s(&cmp_plot),
    ]));
    assert!(stdout.contains("vs ground truth"), "{stdout}");
    for f in ["pf", "kf", "kf-lf", "fir", "avg", "median", "linfit"] {
        assert!(
            stdout.lines().any(|l| l.starts_with(&format!("{f} "))),
            "{f}: {stdout}"
        );
    }
    let json: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap()).expect("last line is JSON");
    assert_eq!(json["reference"], "truth");
    let filters = json["filters"].as_array().unwrap();
    assert_eq!(filters.len(), 7);
    for f in filters {
        let mse = f["filter_mse"].as_f64().unwrap();
        assert!(mse > 0.0 && mse < 1e-3, "{f}");
        assert!(f["prediction_mse"].as_f64().unwrap() > 0.0);
    }
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    assert_eq!(written, json);
    assert!(std::fs::metadata(&cmp_plot).unwrap().len() > 1000);
}

#[test]
fn compare_without_truth_uses_the_measurements() {
    let dir = tempfile::tempdir().unwrap();
    let track = dir.path().join("m.csv");
    let mut text = String::from("x,t,y,z,label\n");
    for k in 0..90 {
        let t = k as f64 / 30.0;
        text.push_str(&format!("{},{t},0.4,0.1,7\n", 0.2 + 0.05 * t));
    }
    std::fs::write(&track, text).unwrap();
    let stdout = ok(&graspd(&[
        "track",
        "--input",
        s(&track),
        "--compare",
        "--horizon",
        "0.5",
        "--particles",
        "512",
    ]));
    assert!(stdout.contains("vs measurements"), "{stdout}");
    let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(json["reference"], "measurements");
    assert_eq!(json["horizon_s"], 0.5);
}

#[test]
fn config_section_is_used() {
    let dir = tempfile::tempdir().unwrap();
    let track = dir.path().join("t.csv");
    std::fs::write(&track, "t,x,y\n0,0.1,0.2\n0.1,0.1,0.2\n0.2,5.0,0.2\n").unwrap();
    // A workspace that ends at x = 1 m rejects the 5 m row.
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[tracking]\nfilter = \"kf\"\nworkspace_max = [1.0, 1.0, 1.0]\n",
    )
    .unwrap();
    let out = dir.path().join("o.csv");
    let r = graspd(&[
        "track",
        "--input",
        s(&track),
        "--config",
        s(&cfg),
        "--out",
        s(&out),
    ]);
    ok(&r);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("kf rejected 1 measurement(s): 1 outside the workspace"),
        "{stderr}"
    );
    // A bad value in the section names its key.
    std::fs::write(&cfg, "[tracking]\nparticles = 0\n").unwrap();
    let e = fails(&graspd(&[
        "track",
        "--input",
        s(&track),
        "--config",
        s(&cfg),
        "--out",
        s(&out),
    ]));
    assert!(e.contains("tracking.particles"), "{e}");
    std::fs::write(&cfg, "[tracking]\nlikelihood = \"cauchy\"\n").unwrap();
    let e = fails(&graspd(&[
        "track",
        "--input",
        s(&track),
        "--config",
        s(&cfg),
        "--out",
        s(&out),
    ]));
    assert!(e.contains("likelihood"), "{e}");
}

#[test]
fn bad_inputs_fail_naming_file_and_row() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.csv");
    let cases: [(&str, &str, &[&str]); 6] = [
        (
            "missing.csv",
            "t,x,z\n0,1,2\n",
            &["missing.csv", "missing column(s) y"],
        ),
        (
            "nan.csv",
            "t,x,y\n0,1,2\n0.1,NaN,2\n",
            &["nan.csv:3", "row 2", "`x`", "NaN"],
        ),
        (
            "inf.csv",
            "t,x,y\n0,1,2\n0.1,1,-inf\n",
            &["inf.csv:3", "row 2", "`y`"],
        ),
        (
            "unsorted.csv",
            "t,x,y\n0,1,2\n0.2,1,2\n0.1,1,2\n",
            &["unsorted.csv:4", "row 3", "not after"],
        ),
        ("empty.csv", "", &["empty.csv", "empty"]),
        (
            "noheader.csv",
            "0,1,2\n0.1,1,2\n",
            &["noheader.csv:1", "header"],
        ),
    ];
    for (name, text, needles) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let e = fails(&graspd(&[
            "track",
            "--input",
            s(&path),
            "--filter",
            "kf",
            "--out",
            s(&out),
        ]));
        for n in needles {
            assert!(e.contains(n), "{name}: `{n}` not in {e}");
        }
        let e = fails(&graspd(&["track", "--input", s(&path), "--compare"]));
        assert!(e.contains(name), "{e}");
    }
    let e = fails(&graspd(&[
        "track",
        "--input",
        s(&dir.path().join("absent.csv")),
        "--out",
        s(&out),
    ]));
    assert!(e.contains("absent.csv"), "{e}");
    let path = dir.path().join("ok.csv");
    std::fs::write(&path, "t,x,y\n0,1,2\n").unwrap();
    let e = fails(&graspd(&[
        "track",
        "--input",
        s(&path),
        "--filter",
        "ukf",
        "--out",
        s(&out),
    ]));
    assert!(e.contains("ukf"), "{e}");
    let e = fails(&graspd(&[
        "track",
        "--input",
        s(&path),
        "--horizon",
        "-1",
        "--out",
        s(&out),
    ]));
    assert!(e.contains("--horizon"), "{e}");
    let e = fails(&graspd(&[
        "track",
        "--input",
        s(&path),
        "--particles",
        "0",
        "--out",
        s(&out),
    ]));
    assert!(e.contains("--particles"), "{e}");
    let e = fails(&graspd(&["track", "--input", s(&path)]));
    assert!(e.contains("--out"), "{e}");
}

#[test]
fn track_gen_rejects_bad_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("g.csv");
    let e = fails(&graspd(&[
        "track-gen",
        "--speed",
        "0.1",
        "--duration",
        "0",
        "--out",
        s(&out),
    ]));
    assert!(e.contains("duration"), "{e}");
    let e = fails(&graspd(&[
        "track-gen",
        "--speed",
        "0.1",
        "--duration",
        "5",
        "--disturbance",
        "wobble=2",
        "--out",
        s(&out),
    ]));
    assert!(e.contains("wobble"), "{e}");
    let e = fails(&graspd(&[
        "track-gen",
        "--speed",
        "NaN",
        "--duration",
        "5",
        "--out",
        s(&out),
    ]));
    assert!(e.contains("speed"), "{e}");
    ok(&graspd(&[
        "track-gen",
        "--speed",
        "-0.02",
        "--duration",
        "2",
        "--disturbance",
        "none",
        "--out",
        s(&out),
    ]));
}
