//! Faults end to end (issue 6 point 7): the whole pipeline runs on the sim (renderer
//! cameras, HSV detector, tracker, planner thread, 1 kHz loop on the simulated Panda) with
//! a deliberately naive test planner creeping toward the seen object; mid-motion one part
//! fails. Each case must end with the arm held still or brought to rest, a recorded and
//! logged reason, and nothing moving toward a stale target.
//!
//! The tests run one at a time (they share the machine's two cores with a real-time loop).

mod support;

use std::sync::Mutex;
use std::sync::atomic::Ordering;
use std::time::Duration;

use graspd::control::{LoopEnd, LoopMode, RestReason};
use graspd::pipeline::{EventKind, Pipeline, PipelineParts, PipelineSnapshot};
use nalgebra::Vector3;
use support::{
    ApproachPlanner, ApproachRecord, DriverFaults, FailAfter, FailingDetector, VanishingWorld,
    max_joint_speed, sim_parts, test_config, wait_for,
};

static SERIAL: Mutex<()> = Mutex::new(());

const SPEED: f64 = 0.12;
const LONG: Duration = Duration::from_secs(40);

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

struct Run {
    pipeline: Pipeline,
    record: std::sync::Arc<Mutex<ApproachRecord>>,
    faults: std::sync::Arc<DriverFaults>,
}

fn start(config: &graspd::config::Config, modify: impl FnOnce(&mut PipelineParts)) -> Run {
    let (planner, record) = ApproachPlanner::new(SPEED);
    let (mut parts, faults) = sim_parts(config, Box::new(planner));
    modify(&mut parts);
    let pipeline = Pipeline::start(config.pipeline_settings(), parts).expect("pipeline starts");
    Run {
        pipeline,
        record,
        faults,
    }
}

fn record(run: &Run) -> ApproachRecord {
    run.record.lock().expect("record").clone()
}

/// Waits until the approach has moved the target `m` metres.
fn wait_for_progress(run: &Run, m: f64) -> PipelineSnapshot {
    let rec = run.record.clone();
    wait_for(&run.pipeline, LONG, "the approach to start", move |_| {
        rec.lock().expect("record").progress_m >= m
    })
}

fn arm(s: &PipelineSnapshot) -> Vector3<f64> {
    Vector3::from(s.loop_stats.position)
}

fn goal(run: &Run) -> Vector3<f64> {
    record(run).goal.expect("an object was seen")
}

/// After the estimate went stale: the arm stays short of the goal, comes to a stop, the
/// naive planner's commands toward the target are dropped, and the planner got no object.
fn assert_held_short_of_the_goal(run: &Run) -> PipelineSnapshot {
    let stale = wait_for(&run.pipeline, LONG, "the estimate to go stale", |s| {
        s.has_event(EventKind::EstimateStale, "is stale")
    });
    let goal = goal(run);
    let d0 = (arm(&stale) - goal).norm();
    // The arm comes to a stop (the naive planner keeps commanding the approach) …
    std::thread::sleep(Duration::from_millis(500));
    wait_for(&run.pipeline, LONG, "the arm to stop", |s| {
        max_joint_speed(s) < 0.02
    });
    // … and stays stopped, short of the goal.
    std::thread::sleep(Duration::from_millis(500));
    let s = run.pipeline.snapshot();
    let d1 = (arm(&s) - goal).norm();
    assert!(
        d1 >= d0 - 0.02,
        "the arm moved {:.3} m toward the stale target (from {d0:.3} to {d1:.3} m)",
        d0 - d1
    );
    assert!(d1 > 0.1, "the arm reached the goal ({d1:.3} m away)");
    assert!(
        max_joint_speed(&s) < 0.05,
        "the arm is not held still: {:?}",
        s.loop_stats.dq
    );
    assert_eq!(s.loop_stats.mode, LoopMode::Tracking, "held, not faulted");
    assert!(s.planner.object_stale);
    assert!(
        s.blocked_commands > 0,
        "the naive planner's commands got through"
    );
    assert!(s.has_event(EventKind::CommandBlocked, "toward the stale target"));
    assert!(
        record(run).unseen_after_seen > 0,
        "the planner was handed a stale object"
    );
    s
}

fn finish_at_rest(run: Run) -> graspd::pipeline::PipelineEnd {
    let end = run.pipeline.finish();
    assert_eq!(
        end.loop_end,
        Some(LoopEnd::StoppedAtRest),
        "{:?}",
        end.snapshot.events
    );
    assert!(end.panicked.is_empty(), "{:?}", end.panicked);
    let dq = end.loop_stats.dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(dq < 0.02, "not at rest at the end: {:?}", end.loop_stats.dq);
    end
}

#[test]
fn without_faults_the_approach_reaches_its_goal() {
    let _s = serial();
    let config = test_config();
    let run = start(&config, |_| {});
    let goal_reached = {
        let rec = run.record.clone();
        wait_for(
            &run.pipeline,
            Duration::from_secs(60),
            "the goal",
            move |s| {
                rec.lock()
                    .expect("record")
                    .goal
                    .is_some_and(|g| (arm(s) - g).norm() < 0.015)
            },
        )
    };
    assert!(!goal_reached.planner.object_stale);
    assert_eq!(goal_reached.blocked_commands, 0);
    assert!(
        goal_reached
            .cameras
            .iter()
            .all(|c| c.frames > 0 && c.detected > 0)
    );
    assert!(goal_reached.measurements > 0);
    // The goal is above the orange of the demo scene (0.70, 0.30, 0.04) m.
    let g = goal(&run);
    assert!(
        (g - Vector3::new(0.70, 0.30, 0.04 + support::ABOVE_M)).norm() < 0.02,
        "{g}"
    );
    finish_at_rest(run);
}

#[test]
fn a_camera_that_stops_delivering_frames_holds_the_arm() {
    let _s = serial();
    let config = test_config();
    let mut budget = None;
    let run = start(&config, |parts| {
        let vision = parts.vision.as_mut().expect("vision");
        let top = &mut vision.cameras[0];
        let inner = std::mem::replace(&mut top.camera, Box::new(Dummy));
        let (camera, b) = FailAfter::new(inner);
        top.camera = Box::new(camera);
        budget = Some(b);
    });
    let budget = budget.expect("wrapped");
    wait_for_progress(&run, 0.08);
    budget.store(2, Ordering::Relaxed);
    assert_held_short_of_the_goal(&run);
    let s = wait_for(
        &run.pipeline,
        LONG,
        "the camera to be reported stopped",
        |s| {
            s.has_event(
                EventKind::CameraStopped,
                "camera `top` stopped delivering frames",
            )
        },
    );
    assert!(s.has_event(
        EventKind::CameraError,
        "test: the camera stopped delivering frames"
    ));
    assert!(s.cameras[0].stopped && !s.cameras[1].stopped);
    assert!(s.status_line(None).contains("STOPPED"));
    finish_at_rest(run);
}

/// A camera that is never used (only fills a slot while the real one is swapped).
struct Dummy;

impl graspd::vision::Camera for Dummy {
    fn name(&self) -> &str {
        "dummy"
    }
    fn grab(&mut self) -> Result<graspd::vision::ImageFrame, graspd::vision::CameraError> {
        Err(graspd::vision::CameraError::EndOfStream {
            camera: "dummy".into(),
        })
    }
}

#[test]
fn a_detector_that_errors_holds_the_arm() {
    let _s = serial();
    let config = test_config();
    let mut switch = None;
    let run = start(&config, |parts| {
        let vision = parts.vision.as_mut().expect("vision");
        let inner = std::mem::replace(
            &mut vision.detector,
            Box::new(
                graspd::vision::detect::hsv::HsvDetector::new(&config.detector.hsv, &[])
                    .expect("hsv"),
            ),
        );
        let (d, fail) = FailingDetector::new(inner);
        vision.detector = Box::new(d);
        switch = Some(fail);
    });
    wait_for_progress(&run, 0.08);
    switch.expect("wrapped").store(true, Ordering::Relaxed);
    let s = assert_held_short_of_the_goal(&run);
    assert!(s.has_event(EventKind::DetectorError, "test: the detector errors"));
    assert!(s.detector_errors > 0);
    finish_at_rest(run);
}

#[test]
fn a_stale_estimate_moves_nothing_toward_it() {
    let _s = serial();
    let config = test_config();
    let mut switch = None;
    let run = start(&config, |parts| {
        let (world, gone) = VanishingWorld::new();
        parts.world.as_mut().expect("sim world").model = Box::new(world);
        switch = Some(gone);
    });
    wait_for_progress(&run, 0.08);
    switch.expect("wrapped").store(true, Ordering::Relaxed);
    let before = run.pipeline.snapshot();
    let s = assert_held_short_of_the_goal(&run);
    // The cameras kept delivering: only the detections stopped.
    for (a, b) in before.cameras.iter().zip(&s.cameras) {
        assert!(b.frames > a.frames && !b.stopped, "{b:?}");
    }
    assert!(!s.has_event(EventKind::DetectorError, ""));
    assert!(s.status_line(None).contains("estimate stale"));
    finish_at_rest(run);
}

#[test]
fn a_driver_error_brings_the_arm_to_rest() {
    let _s = serial();
    let config = test_config();
    let run = start(&config, |_| {});
    wait_for_progress(&run, 0.08);
    run.faults.error_once.store(true, Ordering::Relaxed);
    let fault = wait_for(&run.pipeline, LONG, "the loop fault", |s| {
        s.has_event(EventKind::LoopFault, "driver error `injected`")
    });
    let s = wait_for(&run.pipeline, LONG, "the arm to be held at rest", |s| {
        s.loop_stats.mode == LoopMode::Holding
    });
    assert_eq!(
        s.loop_stats.rest_reason,
        Some(RestReason::Driver("injected"))
    );
    assert!(
        s.planner
            .paused
            .as_deref()
            .is_some_and(|p| p.contains("injected"))
    );
    // The planner is no longer stepped and the arm stays where it came to rest.
    std::thread::sleep(Duration::from_millis(500));
    let later = run.pipeline.snapshot();
    assert!(later.planner_steps <= fault.planner_steps + 1);
    assert!((arm(&later) - arm(&s)).norm() < 0.005);
    assert!(max_joint_speed(&later) < 0.02);
    assert!(
        (arm(&later) - goal(&run)).norm() > 0.1,
        "it did not go on to the goal"
    );
    finish_at_rest(run);
}

#[test]
fn deadline_misses_bring_the_arm_to_rest() {
    let _s = serial();
    if cfg!(debug_assertions) {
        eprintln!(
            "skipped: a debug build misses every 1 ms deadline on its own; \
             run the suite in release (scripts/test.sh)"
        );
        return;
    }
    let mut config = test_config();
    // 50 in a row (50 ms): far above what a loaded 2-core CI machine stalls on its own
    // (at the shipped 5 the loop sometimes paused before the faults were injected), far
    // below the injected 150 ms stalls, each of which counts ~150 missed periods.
    config.control.safety.max_consecutive_misses = 50;
    // The sim robot: a stall counts as a fault only when configured so.
    config.control.safety.sim_missed_deadlines = graspd::config::SimMissPolicy::Rest;
    let run = start(&config, |_| {});
    wait_for_progress(&run, 0.08);
    // Three 150 ms stalls of the robot's packets.
    run.faults.stalls_left.store(3, Ordering::Relaxed);
    wait_for(&run.pipeline, LONG, "the loop fault", |s| {
        s.has_event(EventKind::LoopFault, "consecutive missed 1 ms deadlines")
    });
    let s = wait_for(&run.pipeline, LONG, "the arm to be held at rest", |s| {
        s.loop_stats.mode == LoopMode::Holding
    });
    assert!(
        s.loop_stats.deadline_misses >= 50,
        "{}",
        s.loop_stats.deadline_misses
    );
    assert!(matches!(
        s.loop_stats.rest_reason,
        Some(RestReason::Safety(
            graspd::control::safety::SafetyViolation::DeadlineMisses { .. }
        ))
    ));
    assert!(s.status_line(None).contains("paused: safety"));
    finish_at_rest(run);
}

#[test]
fn sigterm_mid_motion_brings_the_arm_to_rest() {
    let _s = serial();
    let config = test_config();
    // The daemon's own SIGTERM flag (this test's process keeps running after the signal).
    let flag = graspd::service::stop_flag().expect("signal handler");
    let run = start(&config, |_| {});
    let moving = wait_for_progress(&run, 0.08);
    let moving = if max_joint_speed(&moving) > 0.02 {
        moving
    } else {
        wait_for(&run.pipeline, LONG, "the arm to move", |s| {
            max_joint_speed(s) > 0.02
        })
    };
    assert_eq!(moving.loop_stats.mode, LoopMode::Tracking);
    // SAFETY: raising a signal in our own process; the handler above only sets a flag.
    unsafe {
        libc::raise(libc::SIGTERM);
    }
    let started = std::time::Instant::now();
    while !flag.load(Ordering::Relaxed) {
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "SIGTERM did not arrive"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut pipeline = run.pipeline;
    pipeline.request_stop("SIGTERM");
    let run = Run {
        pipeline,
        record: run.record,
        faults: run.faults,
    };
    let end = finish_at_rest(run);
    assert_eq!(end.loop_stats.rest_reason, Some(RestReason::StopRequested));
    assert!(end.snapshot.has_event(EventKind::Stopping, "SIGTERM"));
}

/// The binary, as a user runs it: a replayed camera that runs out of images is reported
/// (the end of the recording, then "stopped delivering frames"); the daemon keeps the arm
/// held and exits 0 at the end.
#[test]
fn graspd_run_reports_a_camera_that_runs_out_and_exits_zero() {
    let _s = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let rendered = dir.path().join("rendered");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_graspd"))
        // Its own runtime directory: the robot lock of this run, not another suite's.
        .env(
            "RUNTIME_DIRECTORY",
            tempfile::tempdir().expect("temp dir").keep(),
        )
        .args([
            "render",
            "--config",
            "config/sim.toml",
            "--format",
            "ppm",
            "--out",
        ])
        .arg(&rendered)
        .output()
        .expect("render");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut folders = Vec::new();
    for cam in ["top", "side"] {
        let folder = dir.path().join(cam);
        std::fs::create_dir(&folder).expect("mkdir");
        for k in 0..5 {
            std::fs::copy(
                rendered.join(format!("{cam}.ppm")),
                folder.join(format!("f{k:03}.ppm")),
            )
            .expect("copy frame");
        }
        folders.push(format!("{:?}", folder.display().to_string()));
    }
    let text = include_str!("../config/sim.toml").replace(
        "[capture]\nbackend = \"sim\"",
        &format!(
            "[capture]\nbackend = \"files\"\nfolders = [{}]\nloop_files = false",
            folders.join(", ")
        ),
    );
    assert!(text.contains("backend = \"files\""));
    let config = dir.path().join("files.toml");
    std::fs::write(&config, text).expect("write config");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_graspd"))
        // Its own runtime directory: the robot lock of this run, not another suite's.
        .env(
            "RUNTIME_DIRECTORY",
            tempfile::tempdir().expect("temp dir").keep(),
        )
        .args(["run", "--duration", "3", "--config"])
        .arg(&config)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .output()
        .expect("run graspd");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("end of the recording"), "{stderr}");
    assert!(
        stderr.contains("camera `top` stopped delivering frames"),
        "{stderr}"
    );
    assert!(stderr.contains("arm at rest"), "{stderr}");
    let last = stderr
        .lines()
        .rev()
        .find(|l| l.contains("status: loop:"))
        .expect("a status line");
    assert!(last.contains("STOPPED"), "{last}");
}

/// The binary with the shipped static plan: SIGTERM while the hand is grasping brings the
/// arm to rest and exits 0.
#[test]
fn graspd_run_sigterm_mid_grasp_rests_and_exits_zero() {
    use std::io::BufRead;
    let _s = serial();
    // The shipped config: a VM stall of the loop (they happen here, up to ~0.1 s) is a
    // reported host stall with the sim robot (`sim_missed_deadlines = "report"`), so it
    // does not end the task before the grasp; deadline faults have their own test.
    let dir = tempfile::tempdir().expect("temp dir");
    let config = dir.path().join("sim.toml");
    let text = include_str!("../config/sim.toml");
    assert!(text.contains("sim_missed_deadlines = \"report\""));
    std::fs::write(&config, text).expect("write config");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_graspd"))
        // Its own runtime directory: the robot lock of this run, not another suite's.
        .env(
            "RUNTIME_DIRECTORY",
            tempfile::tempdir().expect("temp dir").keep(),
        )
        .args(["run", "--config"])
        .arg(&config)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn graspd");
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let reader = std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut log = Vec::new();
    let started = std::time::Instant::now();
    let step = if cfg!(debug_assertions) {
        // A debug build's loop misses every deadline and rests before any task starts.
        "graspd running"
    } else {
        "→ step `4 grasp`"
    };
    loop {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(line) => {
                let hit = line.contains(step);
                log.push(line);
                if hit {
                    break;
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(_) => panic!("graspd ended early:\n{}", log.join("\n")),
        }
        if started.elapsed() > Duration::from_secs(90) {
            let _ = child.kill();
            panic!("no `{step}` within 90 s:\n{}", log.join("\n"));
        }
    }
    // SAFETY: sending a signal to our own child process.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let status = child.wait().expect("wait");
    reader.join().expect("reader");
    log.extend(rx.try_iter());
    let all = log.join("\n");
    assert!(status.success(), "{status:?}\n{all}");
    assert!(all.contains("stopping (SIGTERM)"), "{all}");
    assert!(all.contains("arm at rest"), "{all}");
    if !cfg!(debug_assertions) {
        assert!(all.contains("reason=Some(StopRequested)"), "{all}");
    }
}
