//! A user's view of config errors: `graspd check-config` on malformed files names the
//! file, the line and the key, and exits non-zero; valid files print the effective config.

use std::io::Write;
use std::process::Command;

fn check(text: &str) -> (bool, String, String, String) {
    let mut file = tempfile::Builder::new()
        .suffix(".toml")
        .tempfile()
        .expect("temp file");
    file.write_all(text.as_bytes()).expect("write");
    let path = file.path().display().to_string();
    let out = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(["check-config", &path])
        .output()
        .expect("run graspd");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        path,
    )
}

#[test]
fn shipped_configs_are_valid() {
    for f in ["config/sim.toml", "config/lab.toml"] {
        let path = format!("{}/{f}", env!("CARGO_MANIFEST_DIR"));
        let out = Command::new(env!("CARGO_BIN_EXE_graspd"))
            .args(["check-config", &path])
            .output()
            .expect("run");
        assert!(
            out.status.success(),
            "{f}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            stdout.contains("translational_stiffness = 525.0"),
            "{stdout}"
        );
    }
}

#[test]
fn effective_config_fills_defaults() {
    let (ok, stdout, stderr, _) = check("[robot]\nframe = \"flange\"\n");
    assert!(ok, "{stderr}");
    assert!(stdout.contains("frame = \"flange\""));
    assert!(
        stdout.contains("rotational_damping = 11.0"),
        "paper default filled in: {stdout}"
    );
}

#[test]
fn negative_gain_names_file_line_and_key() {
    let (ok, _, stderr, path) =
        check("# gains\n[control.impedance]\n\ntranslational_stiffness = -5.0\n");
    assert!(!ok);
    assert!(stderr.contains(&format!("{path}:4")), "{stderr}");
    assert!(
        stderr.contains("control.impedance.translational_stiffness"),
        "{stderr}"
    );
    assert!(stderr.contains("> 0"), "says what is allowed: {stderr}");
}

#[test]
fn unknown_key_is_rejected_with_its_line() {
    let (ok, _, stderr, path) =
        check("[control.safety]\ntorque_rate_limit = 900.0\ntorque_limit = 3\n");
    assert!(!ok);
    assert!(stderr.contains(&format!("{path}:3")), "{stderr}");
    assert!(stderr.contains("control.safety.torque_limit"), "{stderr}");
    assert!(stderr.contains("unknown field"), "{stderr}");
    assert!(
        stderr.contains("torque_limits"),
        "lists the allowed keys: {stderr}"
    );
}

#[test]
fn wrong_type_and_syntax_errors_are_located() {
    let (ok, _, stderr, path) = check("[sim]\nseed = \"one\"\n");
    assert!(!ok);
    assert!(
        stderr.contains(&format!("{path}:2")) && stderr.contains("sim.seed"),
        "{stderr}"
    );
    let (ok, _, stderr, path) = check("[sim\nseed = 1\n");
    assert!(!ok);
    assert!(stderr.contains(&format!("{path}:1")), "{stderr}");
}

#[test]
fn limits_beyond_the_panda_are_refused() {
    let (ok, _, stderr, _) =
        check("[control.safety]\ntorque_limits = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 20.0]\n");
    assert!(!ok);
    assert!(
        stderr.contains("control.safety.torque_limits[6]") && stderr.contains("at most 12"),
        "{stderr}"
    );
    let (ok, _, stderr, _) = check("[control.safety]\ntorque_rate_limit = 1500.0\n");
    assert!(!ok && stderr.contains("1000"), "{stderr}");
    let (ok, _, stderr, _) = check("[robot]\nhome_q = [0.0, -0.7, 0.0, 0.5, 0.0, 1.5, 0.7]\n");
    assert!(!ok && stderr.contains("robot.home_q[3]"), "{stderr}");
    let (ok, _, stderr, _) = check("[control.impedance]\nrotational_damping = nan\n");
    assert!(!ok && stderr.contains("rotational_damping"), "{stderr}");
}

#[test]
fn missing_file_is_named() {
    let out = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(["check-config", "/nonexistent/graspd.toml"])
        .output()
        .expect("run");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("/nonexistent/graspd.toml"), "{stderr}");
}
