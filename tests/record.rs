//! `graspd run --duration 10 --record F` on the sim config, read back with the format's
//! own reader (PyPI `mcap` 1.6.0, `tools/mcap_summary.py`) and with `graspd replay`: the
//! arm's frames, the object estimates, both camera images with their boxes and the loop
//! latency series are there at their documented rates (`src/record/mod.rs`), with bounds
//! wide enough for a loaded 2-core machine.

use std::path::Path;
use std::process::Command;

mod cli_support;

/// `(topic, nominal Hz, lowest accepted fraction of it)`. Rates that follow the cameras
/// (boxes, estimates) depend on how fast inference keeps up: only a floor is checked.
const RATES: [(&str, f64, f64); 9] = [
    ("/tf", 51.0, 0.5),
    ("/arm/tcp", 100.0, 0.5),
    ("/arm/joints", 100.0, 0.5),
    ("/control/loop", 10.0, 0.5),
    ("/camera/top/image", 5.0, 0.4),
    ("/camera/side/image", 5.0, 0.4),
    ("/scene/arm", 1.0, 0.5),
    ("/gripper/state", 50.0, 0.5),
    ("/scene/plan", 10.0, 0.5),
];

/// Topics that follow the detector (camera rate, 30 fps nominal): at least this many Hz.
const CAMERA_RATE_FLOOR_HZ: [(&str, f64); 4] = [
    ("/camera/top/annotations", 3.0),
    ("/camera/side/annotations", 3.0),
    ("/scene/objects", 3.0),
    ("/tracker/innovation", 3.0),
];

fn record_ten_seconds(file: &Path) {
    let runtime = tempfile::tempdir().expect("runtime dir");
    let out = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args([
            "run",
            "--duration",
            "10",
            "--record",
            cli_support::path_arg(file),
        ])
        .env("RUNTIME_DIRECTORY", runtime.path())
        .env("NO_COLOR", "1")
        .output()
        .expect("run graspd");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "graspd run failed:\n{stderr}");
    assert!(stderr.contains("recorded"), "{stderr}");
}

/// Messages per second between the first and the last (the definition `graspd replay` uses).
fn rate(count: u64, first_ns: u64, last_ns: u64) -> f64 {
    graspd::record::TopicSummary {
        count,
        first_ns,
        last_ns,
        ..Default::default()
    }
    .rate_hz()
}

fn check_rates(what: &str, rate_of: impl Fn(&str) -> Option<f64>) {
    for (topic, hz, floor) in RATES {
        let r = rate_of(topic).unwrap_or_else(|| panic!("{what}: no topic {topic}"));
        assert!(
            r >= hz * floor && r <= hz * 1.25,
            "{what}: {topic} at {r:.1} Hz, documented {hz} Hz"
        );
    }
    for (topic, floor) in CAMERA_RATE_FLOOR_HZ {
        let r = rate_of(topic).unwrap_or_else(|| panic!("{what}: no topic {topic}"));
        assert!(r >= floor && r <= 31.0, "{what}: {topic} at {r:.1} Hz");
    }
}

#[test]
fn a_ten_second_run_is_recorded_and_reads_back_with_mcaps_own_reader_and_graspd_replay() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("run.mcap");
    record_ten_seconds(&file);

    // graspd replay: our own reader (checks CRCs and every message index entry).
    let (ok, stdout, stderr) =
        cli_support::graspd(&["replay", "--json", cli_support::path_arg(&file)]);
    assert!(ok, "graspd replay failed: {stderr}");
    let summary: serde_json::Value = serde_json::from_str(&stdout).expect("replay JSON");
    let duration = summary["duration_s"].as_f64().expect("duration");
    assert!((9.0..20.0).contains(&duration), "duration {duration} s");
    let topics = summary["topics"].as_array().expect("topics");
    check_rates("graspd replay", |name| {
        topics
            .iter()
            .find(|t| t["topic"] == name)
            .and_then(|t| t["rate_hz"].as_f64())
    });
    let events = summary["events"].as_array().expect("events");
    assert!(
        events
            .iter()
            .any(|e| e["event"]["kind"] == "Stopping" && e["event"]["stage"] == "pipeline"),
        "the stop is a recorded event: {events:?}"
    );
    let (ok, text, _) = cli_support::graspd(&["replay", cli_support::path_arg(&file)]);
    assert!(
        ok && text.contains("/camera/top/image") && text.contains("task events"),
        "{text}"
    );

    // The format's own reader.
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tools/mcap_summary.py");
    let out = Command::new("python3")
        .args([script, cli_support::path_arg(&file)])
        .output()
        .expect("python3");
    if out.status.code() == Some(3) {
        eprintln!(
            "SKIPPED the Python half of this test: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
        return;
    }
    assert!(
        out.status.success(),
        "mcap_summary.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).expect("python JSON");
    assert_eq!(py["indexed"], true, "chunk indexes in the summary");
    let topic = |name: &str| &py["topics"][name];
    check_rates("python mcap", |name| {
        let t = topic(name);
        Some(rate(
            t["count"].as_u64()?,
            t["first_ns"].as_u64()?,
            t["last_ns"].as_u64()?,
        ))
    });
    for (name, schema) in [
        ("/tf", "foxglove.FrameTransforms"),
        ("/scene/objects", "foxglove.SceneUpdate"),
        ("/camera/top/image", "foxglove.CompressedImage"),
        ("/camera/side/annotations", "foxglove.ImageAnnotations"),
        ("/camera/top/calibration", "foxglove.CameraCalibration"),
    ] {
        assert_eq!(topic(name)["schema"], schema, "{name}");
        assert_eq!(topic(name)["schema_encoding"], "jsonschema", "{name}");
        assert_eq!(topic(name)["encoding"], "json", "{name}");
    }
    let children: Vec<&str> = py["tf_children"]
        .as_array()
        .expect("frames")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    for frame in [
        "panda_link0",
        "panda_link7",
        "panda_hand",
        "tcp",
        "tcp_target",
        "camera_top",
        "camera_side",
    ] {
        assert!(
            children.contains(&frame),
            "{frame} not in /tf: {children:?}"
        );
    }
    let images = topic("/camera/top/image")["count"].as_u64().unwrap_or(0)
        + topic("/camera/side/image")["count"].as_u64().unwrap_or(0);
    assert_eq!(
        py["jpeg_images"].as_u64(),
        Some(images),
        "every image is a JPEG"
    );
    for camera in ["top", "side"] {
        let boxes = py["boxes"][format!("/camera/{camera}/annotations")]
            .as_u64()
            .unwrap_or(0);
        assert!(boxes >= 10, "{camera}: {boxes} boxes in 10 s");
    }
    let objects = &py["entities"]["/scene/objects"];
    assert!(
        objects.as_array().is_some_and(|a| !a.is_empty()),
        "object estimates: {objects}"
    );
}

#[test]
fn a_sim_trial_is_recorded_on_its_virtual_clock() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("trial.mcap");
    let (ok, _, stderr) = cli_support::graspd(&[
        "sim",
        "--scenario",
        "conveyor",
        "--speeds",
        "0.06",
        "--trials",
        "2",
        "--record",
        cli_support::path_arg(&file),
        "--trial",
        "1",
    ]);
    assert!(ok, "graspd sim --record failed: {stderr}");
    assert!(stderr.contains("recorded trial 1"), "{stderr}");
    let (ok, stdout, stderr) =
        cli_support::graspd(&["replay", "--json", cli_support::path_arg(&file)]);
    assert!(ok, "graspd replay failed: {stderr}");
    let summary: serde_json::Value = serde_json::from_str(&stdout).expect("replay JSON");
    let topics = summary["topics"].as_array().expect("topics");
    let rate = |name: &str| {
        topics
            .iter()
            .find(|t| t["topic"] == name)
            .and_then(|t| t["rate_hz"].as_f64())
            .unwrap_or_else(|| panic!("no {name} in {topics:?}"))
    };
    // Simulated time: the rates are the documented ones (within a sample of rounding).
    for (name, hz) in [
        ("/arm/tcp", 100.0),
        ("/control/loop", 10.0),
        ("/gripper/state", 50.0),
    ] {
        assert!(
            (rate(name) - hz).abs() < 0.02 * hz,
            "{name}: {} Hz",
            rate(name)
        );
    }
    assert!(rate("/scene/objects") > 10.0, "objects at the camera rate");
    assert!(rate("/tf") > 25.0);
    let events = summary["events"].as_array().expect("events");
    assert!(
        events.iter().any(|e| e["event"]["kind"] == "TrialEnd"
            && e["event"]["message"]
                .as_str()
                .is_some_and(|m| m.contains("trial 1 (conveyor bowl"))),
        "{events:?}"
    );
    assert!(events.iter().any(|e| e["event"]["kind"] == "TaskStep"));
    planned_paths_start_at_the_tcp_and_end_at_the_goal(&file);
    ellipsoids_follow_the_trackers_covariance(&file);
    a_cut_off_copy_is_read_up_to_the_cut(&file, dir.path());
}

/// The messages of `topic` as JSON, with their log times (our reader).
fn messages(file: &Path, topic: &str) -> Vec<(u64, serde_json::Value)> {
    let f = std::fs::File::open(file).expect("open");
    let s = graspd::record::summarize(f, topic).expect("read");
    assert_eq!(
        s.stopped, None,
        "a finished recording is read to its footer"
    );
    s.events
        .iter()
        .map(|(t, text)| (*t, serde_json::from_str(text).expect("JSON")))
        .collect()
}

fn point(v: &serde_json::Value) -> [f64; 3] {
    ["x", "y", "z"].map(|k| v[k].as_f64().expect("coordinate"))
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// `/scene/plan`'s `planned_path` of each motion of the trial: its first point is where
/// the TCP is when the motion starts (`/arm/tcp` measured, at the motion's `start_s`) and
/// its last the motion's goal, where the set-point stands when the motion ends (`/arm/tcp`
/// desired at `start_s + duration_s`).
fn planned_paths_start_at_the_tcp_and_end_at_the_goal(file: &Path) {
    let tcp: Vec<(f64, [f64; 3], [f64; 3])> = messages(file, "/arm/tcp")
        .iter()
        .map(|(_, m)| {
            let t = m["robot_time_s"].as_f64().expect("robot time");
            (t, point(&m["measured"]), point(&m["desired"]))
        })
        .collect();
    let at = |t: f64| {
        tcp.iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .expect("arm samples")
    };
    // Per motion (its start time): duration, first and last point.
    let mut paths: Vec<(f64, f64, [f64; 3], [f64; 3])> = Vec::new();
    for (_, m) in messages(file, "/scene/plan") {
        let entities = m["entities"].as_array().expect("entities");
        assert!(entities.iter().any(|e| e["id"] == "plan"), "{m}");
        for e in entities.iter().filter(|e| e["id"] == "planned_path") {
            let meta = |key: &str| {
                e["metadata"]
                    .as_array()
                    .and_then(|a| a.iter().find(|kv| kv["key"] == key))
                    .and_then(|kv| kv["value"].as_str()?.parse::<f64>().ok())
                    .unwrap_or_else(|| panic!("no {key} in {e}"))
            };
            let points = e["lines"][0]["points"].as_array().expect("line points");
            assert!(points.len() >= 2, "{e}");
            let start = meta("start_s");
            if paths.last().is_none_or(|p| p.0 != start) {
                let last = point(&points[points.len() - 1]);
                paths.push((start, meta("duration_s"), point(&points[0]), last));
            }
        }
    }
    // The conveyor plan: to the wait pose, approach, lift, carry, set down, return.
    assert!(paths.len() >= 4, "{} planned paths", paths.len());
    for (start, duration, first, last) in &paths {
        let (t, measured, _) = at(*start);
        assert!((t - start).abs() < 0.02, "no arm sample near {start} s");
        // The plan starts from the commanded pose; the measured TCP trails it by the
        // tracking error (≈2 cm while the hand lifts a grasped bowl off the moving belt).
        let d = distance(*first, *measured);
        assert!(d < 0.04, "motion at {start} s starts {d} m from the TCP");
        let (_, _, desired) = at(start + duration);
        let d = distance(*last, *desired);
        assert!(
            d < 0.005,
            "motion at {start} s ends {d} m from its set-point"
        );
    }
}

/// `/scene/objects`: each estimate carries its tracker's covariance (metadata
/// `covariance_m2`, the particle filter's particle spread here) and its ellipsoid's axes
/// are 2 × 3σ of it: the ellipsoid follows the covariance as it shrinks and grows.
fn ellipsoids_follow_the_trackers_covariance(file: &Path) {
    let mut sizes = Vec::new();
    for (_, m) in messages(file, "/scene/objects") {
        for e in m["entities"].as_array().expect("entities") {
            let meta = |key: &str| {
                e["metadata"]
                    .as_array()
                    .and_then(|a| a.iter().find(|kv| kv["key"] == key))
                    .and_then(|kv| kv["value"].as_str())
                    .unwrap_or_else(|| panic!("no {key} in {e}"))
                    .to_string()
            };
            assert_eq!(meta("covariance_source"), "tracker");
            let c: Vec<f64> = serde_json::from_str(&meta("covariance_m2")).expect("3×3");
            assert_eq!(c.len(), 9);
            // Independent axes: diagonal; the ellipsoid (second sphere) is axis-aligned.
            let mut want: Vec<f64> = [c[0], c[4], c[8]].iter().map(|v| 6.0 * v.sqrt()).collect();
            let size = &e["spheres"][1]["size"];
            let mut got: Vec<f64> = ["x", "y", "z"]
                .iter()
                .map(|k| size[k].as_f64().expect("size"))
                .collect();
            want.sort_by(f64::total_cmp);
            got.sort_by(f64::total_cmp);
            for k in 0..3 {
                assert!(
                    (got[k] - want[k]).abs() <= 1e-9 + 1e-6 * want[k],
                    "{got:?} {want:?}"
                );
            }
            sizes.push(got[2]);
        }
    }
    assert!(sizes.len() > 50, "{} estimates", sizes.len());
    let (lo, hi) = sizes
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
    assert!(hi > 1.5 * lo, "the ellipsoid never changes: {lo}..{hi} m");
}

/// `graspd replay` of the recording cut off at several byte offsets (a kill): the intact
/// chunks are summarized with a warning naming the offset; only a cut before the first
/// chunk's end is an error; never a panic.
fn a_cut_off_copy_is_read_up_to_the_cut(file: &Path, dir: &Path) {
    let bytes = std::fs::read(file).expect("read");
    let cut_file = dir.join("cut.mcap");
    let path = cli_support::path_arg(&cut_file);
    let mut readable = 0;
    for fraction in [0.0, 0.001, 0.05, 0.3, 0.5, 0.77, 0.999] {
        let cut = 8 + ((bytes.len() - 8) as f64 * fraction) as usize;
        std::fs::write(&cut_file, &bytes[..cut]).expect("write");
        let out = Command::new(env!("CARGO_BIN_EXE_graspd"))
            .args(["replay", "--json", path])
            .output()
            .expect("graspd replay");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!stderr.contains("panicked"), "cut at {cut}: {stderr}");
        assert!(
            stderr.contains("reading stopped at byte") && stderr.contains("without its footer"),
            "cut at {cut}: {stderr}"
        );
        if !out.status.success() {
            assert_eq!(out.status.code(), Some(1), "cut at {cut}: {stderr}");
            assert!(
                stderr.contains("nothing readable"),
                "cut at {cut}: {stderr}"
            );
            continue;
        }
        readable += 1;
        assert!(stderr.contains("warning:"), "{stderr}");
        let s: serde_json::Value = serde_json::from_slice(&out.stdout).expect("replay JSON");
        assert_eq!(s["complete"], false);
        let offset = s["stopped"]["offset"].as_u64().expect("stop offset");
        assert!(offset <= cut as u64, "stopped at {offset}, cut at {cut}");
        assert!(s["messages"].as_u64().is_some_and(|n| n > 0), "{s}");
    }
    // A 1 MiB chunk holds about a second of the trial: all but the earliest cuts keep some.
    assert!(readable >= 4, "{readable} of 7 cuts readable");
}

#[test]
fn record_is_refused_where_there_is_no_trial_to_record() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = dir.path().join("x.mcap");
    let path = cli_support::path_arg(&file);
    let (ok, _, stderr) = cli_support::graspd(&["sim", "--scenario", "step", "--record", path]);
    assert!(
        !ok && stderr.contains("--record records a batch trial"),
        "{stderr}"
    );
    let (ok, _, stderr) = cli_support::graspd(&[
        "sim",
        "--scenario",
        "static",
        "--objects",
        "orange",
        "--trials",
        "1",
        "--record",
        path,
        "--trial",
        "5",
    ]);
    assert!(
        !ok && stderr.contains("--trial 5: the batch has 1 trials"),
        "{stderr}"
    );
    assert!(!file.exists(), "nothing written for a refused --record");
    std::fs::write(&file, b"not a recording").expect("write");
    let (ok, _, stderr) = cli_support::graspd(&["replay", path]);
    assert!(!ok && stderr.contains("not an MCAP file"), "{stderr}");
}

#[test]
fn the_live_view_listens_where_it_says() {
    use std::io::BufRead;
    let runtime = tempfile::tempdir().expect("runtime dir");
    let mut child = Command::new(env!("CARGO_BIN_EXE_graspd"))
        .args(["run", "--duration", "4", "--viewer", "127.0.0.1:0"])
        .env("RUNTIME_DIRECTORY", runtime.path())
        .env("NO_COLOR", "1")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let stderr = child.stderr.take().expect("stderr");
    let mut lines = Vec::new();
    let mut connected = false;
    for line in std::io::BufReader::new(stderr)
        .lines()
        .map_while(Result::ok)
    {
        if let Some(at) = line.find("live view on ws://") {
            let addr = line[at + "live view on ws://".len()..]
                .split_whitespace()
                .next()
                .expect("address")
                .to_string();
            connected = std::net::TcpStream::connect(&addr).is_ok();
        }
        lines.push(line);
    }
    let status = child.wait().expect("wait");
    assert!(status.success(), "{}", lines.join("\n"));
    assert!(
        connected,
        "no live view address or no connection:\n{}",
        lines.join("\n")
    );
    assert!(
        lines.iter().any(|l| l.contains("live view closed after")),
        "{}",
        lines.join("\n")
    );
}
