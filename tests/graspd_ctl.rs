//! `graspd ctl` against a running `graspd run` on the sim (issue 14 point 2, issue 18
//! point 1): status, pause, resume, live gains, stop, and recovery after a scripted driver
//! fault. Every check polls the daemon's state with generous timeouts (a loaded 2-core
//! machine runs these); nothing asserts on a fixed sleep.

mod cli_support;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use cli_support::{Daemon, sim_config_with};
use serde_json::Value;
use toml::Value as T;

const LONG: Duration = Duration::from_secs(120);

/// `graspd ctl --socket S ARGS…`: (exit success, the answer).
fn ctl(socket: &Path, args: &[&str]) -> (bool, Value) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_graspd"))
        .arg("ctl")
        .arg("--socket")
        .arg(socket)
        .args(args)
        .output()
        .expect("run graspd ctl");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let answer = serde_json::from_str(stdout.trim()).unwrap_or_else(|_| {
        panic!(
            "graspd ctl {args:?}: no JSON answer: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.success(), answer)
}

fn status(socket: &Path) -> Value {
    let (ok, v) = ctl(socket, &["status"]);
    assert!(ok, "{v}");
    v
}

/// Polls `status` until `cond` holds.
fn wait_status(socket: &Path, what: &str, cond: impl Fn(&Value) -> bool) -> Value {
    let started = Instant::now();
    loop {
        let s = status(socket);
        if cond(&s) {
            return s;
        }
        assert!(
            started.elapsed() < LONG,
            "timed out waiting for {what}: {s}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn max_speed(s: &Value) -> f64 {
    s["joints"]["dq"]
        .as_array()
        .expect("dq")
        .iter()
        .map(|v| f(v).abs())
        .fold(0.0, f64::max)
}

fn position(s: &Value) -> [f64; 3] {
    let p = s["tcp"]["position"].as_array().expect("tcp position");
    [f(&p[0]), f(&p[1]), f(&p[2])]
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The sim config with the HSV detector and Kalman filter (quick to start), a miss limit a
/// loaded machine cannot reach, the socket in `dir`, and `extra` keys.
fn start(dir: &Path, extra: &[(&str, T)]) -> (Daemon, PathBuf) {
    let socket = dir.join("ctl.sock");
    let mut settings = vec![
        ("detector.backend", T::from("hsv")),
        ("tracking.filter", T::from("kf")),
        ("control.safety.max_consecutive_misses", T::from(100_000)),
        (
            "service.control_socket",
            T::from(socket.display().to_string()),
        ),
    ];
    settings.extend(extra.iter().cloned());
    let mut d = Daemon::start(&sim_config_with(&settings), &[]);
    d.wait_for_log("control socket ready", LONG);
    (d, socket)
}

#[test]
fn status_pause_resume_set_and_stop() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (daemon, socket) = start(dir.path(), &[]);

    // Owner and group may talk to the daemon, nobody else.
    let mode = std::fs::metadata(&socket)
        .expect("the socket")
        .permissions();
    assert_eq!(
        std::os::unix::fs::PermissionsExt::mode(&mode) & 0o777,
        0o660,
        "socket mode"
    );
    let s = status(&socket);
    assert_eq!(s["ok"], true);
    assert_eq!(s["loop"]["mode"], "Tracking", "{s}");
    assert!(s["loop"]["ticks"].as_u64().expect("ticks") > 0);
    assert_eq!(s["joints"]["q"].as_array().expect("q").len(), 7);
    assert!(position(&s).iter().all(|v| v.is_finite()), "{s}");
    assert_eq!(s["tcp"]["orientation"].as_array().expect("xyzw").len(), 4);
    assert!(s["last_stop"]["reason"].is_null(), "{s}");
    assert_eq!(s["last_stop"]["exit_code"], 0);
    assert!(s["loop"]["compute_us"]["p99"].as_f64().is_some());

    // The static plan starts on the first orange; then pause.
    wait_status(&socket, "the task to run", |s| {
        s["task"]["status"] == "running"
    });
    let (ok, v) = ctl(&socket, &["pause"]);
    assert!(ok, "{v}");
    let paused = wait_status(&socket, "the pause", |s| s["task"]["paused"] == true);
    assert!(paused["gripper"]["opening"].as_f64().is_some(), "{paused}");
    // It finished its segment: the arm comes to a stop and the planner is not stepped.
    let still = wait_status(&socket, "the arm to stop", |s| max_speed(s) < 0.01);
    std::thread::sleep(Duration::from_secs(1));
    let later = status(&socket);
    assert_eq!(
        later["task"]["planner_steps"], still["task"]["planner_steps"],
        "stepped while paused"
    );
    assert!(
        distance(position(&later), position(&still)) < 0.003,
        "moved while paused: {still} → {later}"
    );

    let (ok, v) = ctl(&socket, &["resume"]);
    assert!(ok, "{v}");
    let steps = still["task"]["planner_steps"].as_u64().expect("steps");
    wait_status(&socket, "the task to go on", |s| {
        s["task"]["paused"] == false && s["task"]["planner_steps"].as_u64() > Some(steps + 10)
    });

    // Live gains: validated by the config's rules, ramped in by the loop.
    let key = "control.impedance.translational_stiffness";
    let (ok, v) = ctl(&socket, &["set", key, "400"]);
    assert!(ok, "{v}");
    assert_eq!(f(&v["value"]), 400.0, "{v}");
    wait_status(&socket, "the stiffness to ramp to 400 N/m", |s| {
        (f(&s["loop"]["gains"]["translational_stiffness"]) - 400.0).abs() < 0.5
    });
    let (ok, v) = ctl(&socket, &["get", key]);
    assert!(ok, "{v}");
    assert_eq!(f(&v["value"]), 400.0);
    assert!((f(&v["in_use"]) - 400.0).abs() < 0.5, "{v}");
    let (ok, v) = ctl(&socket, &["set", key, "5000"]);
    assert!(!ok, "{v}");
    assert!(
        v["error"]
            .as_str()
            .expect("why")
            .contains("allowed: 0 to 3000"),
        "{v}"
    );
    let (ok, v) = ctl(&socket, &["set", "robot.backend", "franka"]);
    assert!(!ok);
    assert!(
        v["error"]
            .as_str()
            .expect("why")
            .contains("cannot be changed"),
        "{v}"
    );
    let (ok, v) = ctl(&socket, &["recover"]);
    assert!(!ok, "nothing to recover: {v}");

    let (ok, v) = ctl(&socket, &["stop"]);
    assert!(ok, "{v}");
    let (code, log) = daemon.wait(LONG);
    assert_eq!(code, Some(0), "{log}");
    assert!(log.contains("stopping (graspd ctl stop)"), "{log}");
    assert!(
        log.contains("arm at rest; exiting (exit status 0)"),
        "{log}"
    );
    assert!(!socket.exists(), "the socket is removed at exit");
}

#[test]
fn recover_after_a_driver_fault_only_on_request() {
    let dir = tempfile::tempdir().expect("temp dir");
    // A latched driver fault 3 s in that persists for 15 s (recovery refused until then).
    let (daemon, socket) = start(
        dir.path(),
        &[
            ("sim.faults.driver_fault_at_s", T::from(3.0)),
            ("sim.faults.driver_fault_persists_s", T::from(15.0)),
        ],
    );
    let faulted = wait_status(&socket, "the fault", |s| s["loop"]["mode"] == "Faulted");
    assert!(
        faulted["last_stop"]["outstanding"]
            .as_str()
            .is_some_and(|r| r.contains("injected")),
        "{faulted}"
    );
    assert_eq!(faulted["last_stop"]["exit_code"], 4);
    assert!(faulted["task"]["fault"].is_string(), "{faulted}");
    let (ok, v) = ctl(&socket, &["resume"]);
    assert!(!ok, "resume must not clear a fault: {v}");

    // While the cause persists: refused, and nothing moves or steps.
    let (ok, v) = ctl(&socket, &["recover"]);
    assert!(!ok, "{v}");
    assert!(
        v["error"].as_str().expect("why").contains("fault persists"),
        "{v}"
    );
    let held = status(&socket);
    assert_eq!(held["loop"]["mode"], "Faulted");
    let started = Instant::now();
    let recovered = loop {
        std::thread::sleep(Duration::from_secs(1));
        let s = status(&socket);
        assert_eq!(s["loop"]["mode"], "Faulted", "left the fault unasked: {s}");
        assert_eq!(
            s["loop"]["ticks"], held["loop"]["ticks"],
            "the loop commanded while faulted"
        );
        assert_eq!(s["task"]["planner_steps"], held["task"]["planner_steps"]);
        let (ok, v) = ctl(&socket, &["recover"]);
        if ok {
            break v;
        }
        assert!(
            v["error"].as_str().expect("why").contains("fault persists"),
            "{v}"
        );
        assert!(started.elapsed() < LONG, "never recovered: {v}");
    };
    assert!(
        recovered["message"]
            .as_str()
            .expect("message")
            .contains("recovered"),
        "{recovered}"
    );
    let steps = held["task"]["planner_steps"].as_u64().expect("steps");
    let s = wait_status(&socket, "the loop and the task to go on", |s| {
        s["loop"]["mode"] == "Tracking" && s["task"]["planner_steps"].as_u64() > Some(steps)
    });
    assert_eq!(s["last_stop"]["recoveries"], 1);
    assert!(s["last_stop"]["outstanding"].is_null(), "{s}");
    assert!(
        s["last_stop"]["reason"]
            .as_str()
            .expect("kept")
            .contains("injected")
    );
    assert!(s["loop"]["ticks"].as_u64() > held["loop"]["ticks"].as_u64());

    let (ok, v) = ctl(&socket, &["stop"]);
    assert!(ok, "{v}");
    let (code, log) = daemon.wait(LONG);
    assert_eq!(code, Some(0), "recovered, then a requested stop: {log}");
    assert!(log.contains("recovered from"), "{log}");
}
