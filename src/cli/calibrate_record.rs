//! `graspd calibrate record --config FILE --camera NAME --out DIR [--with-joints]
//! [--count N] [--board COLSxROWS] [--square M]`: takes the calibration images (and, with
//! `--with-joints`, the joint angles) that `graspd calibrate intrinsics` and
//! `graspd calibrate extrinsics` read.
//!
//! The named camera is opened through the `[capture]` backend (sim, files, v4l2) and one
//! frame is grabbed to check it. With `--with-joints` the `[robot]` driver (sim, or franka
//! with the `hardware` feature) runs the teach-mode loop
//! ([`graspd::motion::teach::CompliantArm`]: zero stiffness, damping only), so the arm
//! stays where it is and a person guides it by hand; nothing here ever commands a motion.
//! In the sim a `[teach.sim_hand]` path, if the config has one, pushes the arm as in
//! `graspd teach`.
//!
//! Every line on stdin takes a shot: the first frame captured after the line arrived
//! ([`graspd::calibrate::record::fresh_frame`]) goes to `DIR/pose_NNN.png` and, with
//! `--with-joints`, the joint angles at that frame's capture time (interpolated in the
//! loop's published states, [`graspd::calibrate::record::SampledArm`]) to
//! `DIR/POSES.csv`. stderr says whether the checkerboard was found, so a bad shot can be
//! taken again. `q` or the end of input finishes, as does `--count N` after N shots and
//! SIGINT/SIGTERM: the arm is brought to rest and held, the files are already synced, the
//! exit status is 0 and a JSON summary goes to stdout. A camera that fails or a driver
//! error ends the recording with that error, the arm at rest and a non-zero status; the
//! shots taken so far stay a valid data set.

use std::io::BufRead as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use graspd::assembly::{self, cameras::open_named_camera};
use graspd::calibrate::record::{
    RecordingFolder, SampledArm, ShotCommand, fresh_frame, parse_shot_command,
};
use graspd::calibrate::{Checkerboard, CornerOptions, GrayImage, find_board_corners};
use graspd::config::Config;
use graspd::control::LoopEnd;
use graspd::robot::{RobotBackend, RobotUse};
use graspd::sim::world::World;
use graspd::vision::config::CaptureBackend;
use graspd::vision::frame::{ImageFrame, monotonic_now};

use super::calibrate::{BoardArgs, configured_camera};
use super::common::load_model;

/// Arguments of `graspd calibrate record`.
#[derive(clap::Args)]
pub struct RecordArgs {
    /// The TOML config: `[[cameras]]`, `[capture]` and, with --with-joints, `[robot]`.
    #[arg(long)]
    pub config: PathBuf,
    /// The `[[cameras]]` entry to record from.
    #[arg(long)]
    pub camera: String,
    /// Output folder (created; must not hold a recording yet).
    #[arg(long)]
    pub out: PathBuf,
    /// Also record the robot's joint angles at every image into DIR/POSES.csv (the arm is
    /// compliant: guide it by hand between shots).
    #[arg(long)]
    pub with_joints: bool,
    /// Stop after this many shots (1 to 100000).
    #[arg(long, value_parser = graspd::bounds::flag::<usize>(SHOTS))]
    pub count: Option<usize>,
    /// The board looked for in every shot.
    #[command(flatten)]
    pub board: BoardArgs,
    /// Longest wait for a frame newer than the request (s, 1 ms to an hour).
    #[arg(long, value_name = "S", default_value_t = 5.0,
          value_parser = graspd::bounds::flag::<f64>(FRAME_TIMEOUT_S))]
    pub frame_timeout: f64,
}

/// `calibrate record --count`.
pub const SHOTS: graspd::bounds::Bounds = graspd::bounds::Bounds::new(1.0, 100_000.0, "shots");
/// `calibrate record --frame-timeout`.
pub const FRAME_TIMEOUT_S: graspd::bounds::Bounds = graspd::bounds::Bounds::new(0.001, 3600.0, "s");

/// Why the recording ended without an error.
#[derive(Clone, Copy)]
enum Finish {
    Quit,
    EndOfInput,
    Count,
    Signal,
}

impl Finish {
    fn text(self) -> &'static str {
        match self {
            Finish::Quit => "q",
            Finish::EndOfInput => "end of input",
            Finish::Count => "--count",
            Finish::Signal => "signal",
        }
    }
}

/// The lines of stdin, each with the host time it arrived; the channel closes at the end.
fn stdin_lines() -> Result<crossbeam_channel::Receiver<(Duration, String)>> {
    let (tx, rx) = crossbeam_channel::unbounded();
    std::thread::Builder::new()
        .name("graspd-stdin".into())
        .spawn(move || {
            let stdin = std::io::stdin();
            for line in stdin.lock().lines() {
                let Ok(line) = line else { break };
                if tx.send((monotonic_now(), line)).is_err() {
                    break;
                }
            }
        })
        .context("starting the stdin reader thread")?;
    Ok(rx)
}

/// The board report of one shot.
fn board_report(frame: &ImageFrame, board: &Checkerboard, name: &str) -> (bool, String) {
    let found = GrayImage::from_frame(frame)
        .and_then(|gray| find_board_corners(&gray, board, name, &CornerOptions::default()));
    match found {
        Ok(c) => (
            true,
            format!(
                "board {} found ({} corners)",
                board.size_text(),
                c.points.len()
            ),
        ),
        Err(e) => (
            false,
            format!(
                "board {} NOT found ({e}); this shot is kept but calibration will skip it — \
                 show the whole board and press Enter to take another",
                board.size_text()
            ),
        ),
    }
}

/// Counters of the session, for the summary.
#[derive(Default)]
struct Tally {
    shots: usize,
    board_found: usize,
}

/// Takes shots until a finish or an error.
#[allow(clippy::too_many_arguments)]
fn shoot_until_done(
    args: &RecordArgs,
    camera: &mut dyn graspd::vision::capture::Camera,
    restamp: bool,
    timeout: Duration,
    board: &Checkerboard,
    folder: &mut RecordingFolder,
    arm: Option<&SampledArm>,
    signal: &AtomicBool,
    tally: &mut Tally,
) -> Result<Finish> {
    let lines = stdin_lines()?;
    eprintln!(
        "recording camera `{}` into {}: press Enter for a shot, q (or end of input) to finish{}",
        args.camera,
        folder.dir().display(),
        if arm.is_some() {
            "; the arm is compliant: guide it by hand between shots"
        } else {
            ""
        }
    );
    loop {
        if args.count.is_some_and(|n| tally.shots >= n) {
            return Ok(Finish::Count);
        }
        if signal.load(Ordering::Relaxed) {
            return Ok(Finish::Signal);
        }
        if let Some(a) = arm {
            a.check()?;
        }
        let (requested, line) = match lines.recv_timeout(Duration::from_millis(20)) {
            Ok(x) => x,
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => continue,
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                return Ok(Finish::EndOfInput);
            }
        };
        match parse_shot_command(&line) {
            ShotCommand::Quit => return Ok(Finish::Quit),
            ShotCommand::Unknown(text) => {
                eprintln!("`{text}`: press Enter (an empty line) for a shot, q to finish");
                continue;
            }
            ShotCommand::Capture => {}
        }
        let frame = fresh_frame(camera, requested, restamp, timeout)?;
        let q = match arm {
            Some(a) => {
                let q = a.joints_at(&frame.camera, frame.capture_time)?;
                a.check()?;
                Some(q)
            }
            None => None,
        };
        let name = folder.save(&frame, q.as_ref())?;
        tally.shots += 1;
        let (found, report) = board_report(&frame, board, &name);
        tally.board_found += usize::from(found);
        let joints = q.map_or_else(String::new, |q| {
            let angles: Vec<String> = q.iter().map(|v| format!("{v:.4}")).collect();
            format!("; q = [{}] rad", angles.join(", "))
        });
        eprintln!("{name}: {report}{joints}");
    }
}

/// Runs `graspd calibrate record`.
pub fn run_record(args: &RecordArgs) -> Result<()> {
    let config = Config::load(&args.config)?;
    let camera_config = configured_camera(&args.config, &args.camera)?;
    let board = args.board.checkerboard()?;
    let timeout = FRAME_TIMEOUT_S
        .seconds(args.frame_timeout)
        .map_err(|e| anyhow::anyhow!("--frame-timeout {}: {e}", args.frame_timeout))?;
    let mut folder = RecordingFolder::create(&args.out)?;

    let world = Arc::new(Mutex::new(World::demo()));
    let mut camera = open_named_camera(
        &config.cameras,
        &config.capture,
        &args.camera,
        world,
        config.sim.seed,
    )?;
    // The sim and folder replays do not stamp on CLOCK_MONOTONIC; V4L2 does.
    let restamp = config.capture.backend != CaptureBackend::V4l2;
    let probe = fresh_frame(camera.as_mut(), monotonic_now(), restamp, timeout)
        .with_context(|| format!("checking camera `{}` before recording", args.camera))?;
    if (probe.width, probe.height) != (camera_config.width, camera_config.height) {
        bail!(
            "camera `{}` delivers {}x{} frames but the config says {}x{}; fix [[cameras]] \
             width/height (or the camera's mode)",
            args.camera,
            probe.width,
            probe.height,
            camera_config.width,
            camera_config.height
        );
    }

    let signal = graspd::service::stop_flag().context("installing the SIGINT handler")?;
    let _hangup =
        graspd::service::hangup::Hangup::install().context("installing the SIGHUP handler")?;
    let _robot_lock = match (args.with_joints, config.robot.backend) {
        (true, RobotBackend::Franka) => Some(super::run::lock_robot(&config)?),
        _ => None,
    };
    let arm = if args.with_joints {
        let model = load_model(&config)?;
        let robot = assembly::robot_driver(&config, &model, RobotUse::CalibrateRecord)?;
        for note in &robot.notes {
            eprintln!("warning: {note}");
        }
        let driver = robot.driver;
        Some(SampledArm::start_compliant(
            config.teach_setup(),
            model,
            driver,
        )?)
    } else {
        None
    };

    let mut tally = Tally::default();
    let outcome = shoot_until_done(
        args,
        camera.as_mut(),
        restamp,
        timeout,
        &board,
        &mut folder,
        arm.as_ref(),
        &signal,
        &mut tally,
    );
    let rest = arm.map(SampledArm::finish).transpose();
    let kept = format!(
        "the {} shots taken are kept in {}",
        tally.shots,
        folder.dir().display()
    );
    let finish = outcome.with_context(|| kept.clone())?;
    let end = rest.with_context(|| kept.clone())?;
    if let Some((end, _)) = &end
        && *end != LoopEnd::StoppedAtRest
    {
        bail!("the control loop ended with {end:?} instead of holding the arm at rest; {kept}");
    }
    let poses = folder.poses_path();
    println!(
        "{}",
        serde_json::json!({
            "camera": args.camera,
            "out": folder.dir().display().to_string(),
            "shots": tally.shots,
            "board_found": tally.board_found,
            "board": board.size_text(),
            "poses": poses.exists().then(|| poses.display().to_string()),
            "finished_by": finish.text(),
            "arm_at_rest": end.map(|_| true),
        })
    );
    Ok(())
}
