//! `graspd teach` end to end on the sim: the shipped demos are reproduced by their
//! command, the recording follows the guiding hand, and bad setups fail cleanly.

use std::process::Command;

use graspd::motion::demo::Demonstration;

fn graspd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_graspd"))
}

fn root(p: &str) -> String {
    format!("{}/{p}", env!("CARGO_MANIFEST_DIR"))
}

fn data_rows(text: &str) -> Vec<&str> {
    text.lines().filter(|l| !l.starts_with('#')).collect()
}

#[test]
fn shipped_demo_is_what_the_command_makes() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("orange_pick.csv");
    let status = graspd()
        .args([
            "teach",
            "--config",
            &root("config/teach/orange_pick.toml"),
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("run");
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&status.stdout).expect("json summary");
    assert_eq!(summary["samples"], 3500);
    let made = std::fs::read_to_string(&out).expect("read");
    let shipped = std::fs::read_to_string(root("models/demos/orange_pick.csv")).expect("shipped");
    assert_eq!(data_rows(&made), data_rows(&shipped));
    assert!(made.contains("# made by: graspd teach --config"));
}

#[test]
fn shipped_demos_load_and_show_their_motion() {
    // (file, displacement m, rotation rad) as documented in models/demos/README.md
    let expected = [
        ("orange_pick", 0.08, 45f64.to_radians()),
        (
            "orange_place",
            (0.03f64 * 0.03 + 0.05 * 0.05).sqrt(),
            30f64.to_radians(),
        ),
        (
            "bottle_pick",
            (0.2f64 * 0.2 + 0.12 * 0.12).sqrt(),
            90f64.to_radians(),
        ),
        (
            "bottle_place",
            (0.05f64 * 0.05 + 0.03 * 0.03).sqrt(),
            60f64.to_radians(),
        ),
    ];
    for (name, displacement, rotation) in expected {
        let demo = Demonstration::load(std::path::Path::new(&root(&format!(
            "models/demos/{name}.csv"
        ))))
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        let (s, e) = (demo.start(), demo.end());
        let d = (e.position - s.position).norm();
        let r = s.orientation.angle_to(&e.orientation);
        // The compliant arm lags the hand's spring a little: within 3 mm and 0.01 rad.
        assert!(
            (d - displacement).abs() < 0.003,
            "{name}: displacement {d} vs {displacement}"
        );
        assert!(
            (r - rotation).abs() < 0.01,
            "{name}: rotation {r} vs {rotation}"
        );
        assert!(demo.samples().len() >= 3000);
    }
}

#[test]
fn a_dmp_learned_from_a_shipped_demo_reproduces_it() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("rollout.csv");
    let o = graspd()
        .args([
            "dmp",
            "--demo",
            &root("models/demos/bottle_pick.csv"),
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(v["rmse_to_demo_m"].as_f64().expect("rmse") < 0.002, "{v}");
    assert!(v["goal_error_m"].as_f64().expect("goal") < 0.001, "{v}");
}

#[test]
fn teaching_without_a_path_in_the_sim_is_refused() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = dir.path().join("t.toml");
    std::fs::write(&cfg, "[teach]\ntranslational_damping = 5.0\n").expect("write");
    let out = dir.path().join("d.csv");
    let o = graspd()
        .args(["teach", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run");
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("teach.sim_hand") && err.contains("at least 2 waypoints"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn a_path_into_a_joint_limit_stops_safely_and_saves_nothing() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = dir.path().join("t.toml");
    // Drag the TCP 60 cm down into the table region: the elbow runs into joint 4's limit.
    std::fs::write(
        &cfg,
        "[teach.sim_hand]\nwaypoints = [[0.0, 0.307, 0.0, 0.487, 1.0, 0.0, 0.0, 0.0], \
         [2.0, 0.307, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0], [4.0, 0.0, 0.0, 0.1, 0.0, 1.0, 0.0, 0.0]]\n",
    )
    .expect("write");
    let out = dir.path().join("d.csv");
    let o = graspd()
        .args(["teach", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("safety layer") && err.contains("nothing was saved"),
        "{err}"
    );
    assert!(!out.exists());
}
