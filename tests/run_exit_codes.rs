//! `graspd run`'s exit status says why it ended (issue 14 point 3; the codes are
//! `graspd::service::exit_code`): a requested stop exits 0, a safety stop 3, a robot
//! driver fault 4 — the faults scripted through `[sim.faults]` with
//! `service.on_fault = "exit"` (the default, `hold`, stays up: tests/graspd_ctl.rs).

mod cli_support;

use std::time::Duration;

use cli_support::{Daemon, sim_config_with};
use graspd::service::exit_code;
use toml::Value;

const LONG: Duration = Duration::from_secs(120);

/// The shipped sim config with the arm holding still (idle planner) and a deadline-miss
/// limit a loaded 2-core machine cannot reach by itself: these tests are about the other
/// stop reasons.
fn config(extra: &[(&str, Value)]) -> String {
    let mut settings = vec![
        ("pipeline.planner", Value::from("idle")),
        (
            "control.safety.max_consecutive_misses",
            Value::from(100_000),
        ),
        // On a loaded CI machine a detection can arrive ~0.45 s after its capture (seen:
        // capture→measurement p99 433 ms), so the default 0.5 s limit reported a stale
        // estimate as a fault in a run that had none; these tests check exit codes, not
        // how soon an estimate goes stale (as tests/support does for the pipeline tests).
        ("pipeline.stale_after_s", Value::from(1.0)),
    ];
    settings.extend(extra.iter().cloned());
    sim_config_with(&settings)
}

#[test]
fn duration_elapsed_exits_zero() {
    let (code, log) = Daemon::start(&config(&[]), &["--duration", "2"]).wait(LONG);
    assert_eq!(code, Some(i32::from(exit_code::REQUESTED_STOP)), "{log}");
    assert!(log.contains("stopping (--duration elapsed)"), "{log}");
    assert!(log.contains("arm at rest"), "{log}");
    // The end-of-run summary: what was done, then the loop's statistics against the budget.
    assert!(
        log.contains("summary: 0 objects placed; no faults"),
        "{log}"
    );
    assert!(log.contains("summary: loop: "), "{log}");
    assert!(log.contains("against a 300 µs budget"), "{log}");
}

#[test]
fn sigint_is_logged_as_sigint_and_exits_zero() {
    let mut d = Daemon::start(&config(&[]), &[]);
    d.wait_for_log("graspd running", LONG);
    d.signal(libc::SIGINT);
    let (code, log) = d.wait(LONG);
    assert_eq!(code, Some(0), "{log}");
    assert!(log.contains("stopping (SIGINT)"), "{log}");
    assert!(!log.contains("stopping (SIGTERM)"), "{log}");
}

#[test]
fn a_safety_stop_exits_three() {
    let cfg = config(&[
        ("service.on_fault", Value::from("exit")),
        ("sim.faults.non_finite_state_at_s", Value::from(1.0)),
    ]);
    let (code, log) = Daemon::start(&cfg, &[]).wait(LONG);
    assert_eq!(code, Some(i32::from(exit_code::SAFETY_STOP)), "{log}");
    assert!(log.contains("safety: non-finite q at index 3"), "{log}");
    assert!(log.contains("exit status 3"), "{log}");
}

#[test]
fn a_driver_fault_exits_four() {
    let cfg = config(&[
        ("service.on_fault", Value::from("exit")),
        ("sim.faults.driver_fault_at_s", Value::from(1.0)),
    ]);
    let (code, log) = Daemon::start(&cfg, &[]).wait(LONG);
    assert_eq!(code, Some(i32::from(exit_code::DRIVER_ERROR)), "{log}");
    assert!(log.contains("driver error `injected`"), "{log}");
}

#[test]
fn a_bad_flag_is_a_usage_error() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(["run", "--no-such-flag"])
        .output()
        .expect("run graspd");
    assert_eq!(out.status.code(), Some(i32::from(exit_code::USAGE_ERROR)));
}

#[test]
fn a_bad_config_is_a_startup_error() {
    let cfg = config(&[(
        "control.impedance.translational_stiffness",
        Value::from(-1.0),
    )]);
    let (code, log) = Daemon::start(&cfg, &[]).wait(LONG);
    assert_eq!(code, Some(i32::from(exit_code::STARTUP_ERROR)), "{log}");
    assert!(log.contains("translational_stiffness"), "{log}");
}

/// With `service.on_fault = "hold"` (the default) the daemon stays up after the fault
/// scripted by `fault_key` and holds the arm; a SIGTERM then still exits with the fault's
/// code (the fault was never recovered), which the unit does not restart.
fn held_fault_then_sigterm(fault_key: &str) -> (Option<i32>, String) {
    let mut d = Daemon::start(&config(&[(fault_key, Value::from(1.0))]), &[]);
    d.wait_for_log("the control loop brought the arm to rest", LONG);
    d.signal(libc::SIGTERM);
    d.wait(LONG)
}

#[test]
fn a_held_driver_fault_stopped_by_sigterm_exits_four() {
    let (code, log) = held_fault_then_sigterm("sim.faults.driver_fault_at_s");
    assert_eq!(code, Some(i32::from(exit_code::DRIVER_ERROR)), "{log}");
    assert!(log.contains("stopping (SIGTERM)"), "{log}");
}

#[test]
fn a_held_safety_stop_stopped_by_sigterm_exits_three() {
    let (code, log) = held_fault_then_sigterm("sim.faults.non_finite_state_at_s");
    assert_eq!(code, Some(i32::from(exit_code::SAFETY_STOP)), "{log}");
    assert!(log.contains("stopping (SIGTERM)"), "{log}");
    assert!(log.contains("stopped with a fault outstanding"), "{log}");
}
