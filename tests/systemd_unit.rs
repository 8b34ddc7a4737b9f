//! `systemd/graspd.service` passes `systemd-analyze verify` cleanly and rates an exposure
//! of at most 4.0 in `systemd-analyze security --offline=yes` (scripts/check-unit.sh,
//! with the installed binary's path replaced by the one cargo built).

use std::process::Command;

#[test]
fn the_unit_verifies_cleanly_and_rates_at_most_4() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/check-unit.sh");
    let out = Command::new("sh")
        .arg(script)
        .env("BIN", env!("CARGO_BIN_EXE_graspd"))
        .output()
        .expect("run scripts/check-unit.sh");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(77) {
        eprintln!("skipped: {stderr}");
        return;
    }
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("verify: clean") && stdout.contains("security: exposure"),
        "{stdout}"
    );
}

/// The values of every `KEY=` line of the unit's `[Service]` section, split on spaces.
fn service_values(unit: &str, key: &str) -> Vec<String> {
    let prefix = format!("{key}=");
    unit.lines()
        .filter_map(|l| l.trim().strip_prefix(prefix.as_str()))
        .flat_map(|v| v.split_whitespace().map(str::to_string))
        .collect()
}

/// Issue 18 point 1: a robot fault never restarts the daemon into motion. Every exit code
/// that means a fault or a robot someone else drives (`graspd::service::exit_code`: safety
/// stop, driver error or reflex, missed deadlines, locked) is in `RestartPreventExitStatus=`,
/// and the others are not (a requested stop is no failure; after a start-up error, e.g. the
/// robot not reachable yet, or a failed camera or detector thread the robot itself is not
/// in a fault, so `Restart=on-failure` tries again, at most `StartLimitBurst` times).
#[test]
fn the_unit_never_restarts_after_a_robot_fault() {
    use graspd::service::exit_code::*;
    let unit = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/systemd/graspd.service"
    ))
    .expect("systemd/graspd.service");
    assert_eq!(service_values(&unit, "Restart"), ["on-failure"]);
    let prevented = service_values(&unit, "RestartPreventExitStatus");
    for code in [SAFETY_STOP, DRIVER_ERROR, DEADLINE_MISSES, ROBOT_LOCKED] {
        assert!(
            prevented.contains(&code.to_string()),
            "exit code {code} restarts the unit: RestartPreventExitStatus={prevented:?}"
        );
    }
    for code in [REQUESTED_STOP, STARTUP_ERROR, USAGE_ERROR, STAGE_FAILED] {
        assert!(
            !prevented.contains(&code.to_string()),
            "exit code {code} should not be in RestartPreventExitStatus={prevented:?}"
        );
    }
}
