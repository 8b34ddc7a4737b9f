//! `graspd run --config FILE`: the daemon, as the systemd service runs it.
//!
//! Starts the pipeline ([`graspd::pipeline::Pipeline`]: capture per camera, inference,
//! estimation, planner, and the 1 kHz loop on its own real-time thread) on the configured
//! backends, tells systemd READY, pets the watchdog while the loop ticks, logs a status
//! line every `service.stats_interval_s` (loop statistics, frame and detection rate per
//! camera, tracker state, task step), and on SIGTERM/SIGINT (or after `--duration`) stops
//! the planner, brings the arm to rest and exits. The exit status says why it ended
//! ([`graspd::service::exit_code`]): 0 for a requested stop with no fault outstanding,
//! 3/4/5 when a safety stop, robot fault or deadline-miss stop was still outstanding,
//! 6 when a stage failed. After a fault it holds the arm and waits for `graspd ctl
//! recover` (`service.on_fault = "hold"`), or exits with the fault's code (`"exit"`).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use graspd::assembly::planner::planner_from_config;
use graspd::assembly::{self, AssembledRobot};
use graspd::bounds::{self, Bounds};
use graspd::control::{LoopMode, LoopStats};
use graspd::pipeline::{Pipeline, PipelineSnapshot, tap};
use graspd::service;
use graspd::service::stop_signal::StopSignals;

use super::common::{load_config, load_model};
use super::{run_control, run_outcome};

/// `run --duration`: 1 ms to a year.
pub const RUN_DURATION_S: Bounds = Bounds::new(0.001, 31_536_000.0, "s");

/// Arguments of `graspd run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Config file (default: the embedded config/sim.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Stop (bringing the arm to rest) after this many seconds (1 ms to a year); default:
    /// run until SIGTERM.
    #[arg(long, value_name = "S", allow_hyphen_values = true,
          value_parser = bounds::flag::<f64>(RUN_DURATION_S))]
    pub duration: Option<f64>,
    /// Connect to the robot, read and print its state, and exit without moving it.
    #[arg(long)]
    pub dry_run: bool,
    /// Record the run into this MCAP file (arm, cameras, boxes, tracks, loop statistics,
    /// events; opens in Foxglove and PlotJuggler; `graspd replay FILE` summarizes it).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Serve the same topics live to Foxglove (WebSocket, `foxglove.websocket.v1`) on
    /// ADDR (default 127.0.0.1:8765): Open connection → Foxglove WebSocket → ws://ADDR.
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = graspd::record::live::DEFAULT_ADDR)]
    pub viewer: Option<String>,
}

fn log_stats(s: &LoopStats) {
    tracing::info!(
        ticks = s.ticks,
        misses = s.deadline_misses,
        p50_us = format!("{:.1}", s.latency.p50_us),
        p99_us = format!("{:.1}", s.latency.p99_us),
        max_us = format!("{:.1}", s.latency.max_us),
        compute_p50_us = format!("{:.1}", s.compute.p50_us),
        mode = ?s.mode,
        "control loop"
    );
}

/// The robot's lock ([`service::instance_lock`]): keyed `sim` or by the robot's address.
/// Held by another process → exit 7 ([`service::exit_code::ROBOT_LOCKED`]).
pub(super) fn lock_robot(
    config: &graspd::config::Config,
) -> Result<service::instance_lock::InstanceLock> {
    use service::exit_code::{ExitWith, ROBOT_LOCKED};
    use service::instance_lock::{InstanceLock, InstanceLockError};
    let robot = assembly::lock_key(config);
    match InstanceLock::acquire(robot) {
        Ok(lock) => Ok(lock),
        Err(e @ InstanceLockError::Held { .. }) => {
            Err(ExitWith::new(ROBOT_LOCKED, e.to_string()).into())
        }
        Err(e) => Err(e.into()),
    }
}

/// Runs the daemon until stopped.
pub fn run(args: &RunArgs) -> Result<()> {
    // First of all: a SIGHUP from here on is logged, never the end of the process.
    let hangup = service::hangup::Hangup::install().context("installing the SIGHUP handler")?;
    let config = load_config(args.config.as_deref())?;
    service::init_logging(&config.service.log_level);
    // One instance per robot, before connecting to it or moving it.
    let _robot_lock = lock_robot(&config)?;
    let model = load_model(&config)?;
    let AssembledRobot {
        mut driver,
        notes: model_notes,
        ..
    } = assembly::robot_driver(&config, &model, graspd::robot::RobotUse::Task)?;
    if args.dry_run {
        let state = driver.read_state().context("reading the robot state")?;
        println!(
            "{}",
            serde_json::json!({
                "driver": driver.name(),
                "q": state.q.as_slice(),
                "dq": state.dq.as_slice(),
                "tau_measured": state.tau_measured.as_slice(),
                "time_s": state.time.as_secs_f64(),
                "model_disagreements": model_notes,
            })
        );
        return Ok(());
    }
    let signals = StopSignals::install().context("installing the SIGTERM and SIGINT handlers")?;
    let planner = planner_from_config(&config);
    let hand = assembly::hardware_gripper(&config)?;
    let (parts, notes) = assembly::parts_with_gripper(&config, model, driver, planner, hand)?;
    for note in &notes {
        tracing::warn!("{note}");
    }
    let (taps, tap_ends) = if args.record.is_some() || args.viewer.is_some() {
        let (t, r) = tap::taps(graspd::record::IMAGE_HZ);
        (t, Some(r))
    } else {
        (tap::TapSenders::off(), None)
    };
    let mut pipeline = Pipeline::start_tapped(config.pipeline_settings(), parts, taps)?;
    let ctl_stop = Arc::new(AtomicBool::new(false));
    let _control = run_control::start(&config, &pipeline, Arc::clone(&ctl_stop))?;
    let recorder = match tap_ends {
        Some(ends) => Some(super::common::start_recorder(
            args.record.as_deref(),
            args.viewer.as_deref(),
            &config,
            &pipeline,
            ends,
        )?),
        None => None,
    };
    service::notify_ready("pipeline running");
    tracing::info!(
        planner = ?config.pipeline.planner,
        "graspd running; SIGTERM brings the arm to rest and exits"
    );

    let started = Instant::now();
    // Colour only on a terminal (not under journald, not with NO_COLOR).
    let colour = std::io::IsTerminal::is_terminal(&std::io::stderr())
        && std::env::var_os("NO_COLOR").is_none()
        && std::env::var_os("JOURNAL_STREAM").is_none();
    let shared = pipeline.shared();
    let watchdog = service::watchdog_period();
    let mut last_pet = Instant::now();
    let mut last_log = Instant::now();
    let mut last_ticks = 0;
    let mut host_stalls = 0;
    let mut previous: Option<PipelineSnapshot> = Some(pipeline.snapshot());
    let mut failure: Option<String> = None;
    let log_every = config.service.stats_interval();
    while !pipeline.is_control_finished() {
        std::thread::sleep(Duration::from_millis(10));
        let s = pipeline.loop_stats();
        if s.host_stalls > host_stalls {
            host_stalls = s.host_stalls;
            tracing::warn!(
                host_stalls,
                max_in_a_row = s.max_consecutive_misses,
                "host stall: {} or more 1 ms deadlines missed in a row; the simulated arm \
                 paused with the loop, no command was lost (not a robot fault; \
                 control.safety.sim_missed_deadlines = \"rest\" makes it one)",
                config.control.safety.max_consecutive_misses
            );
        }
        if let Some(period) = watchdog
            && last_pet.elapsed() >= period
            && (s.ticks > last_ticks || s.mode == LoopMode::Faulted)
        {
            service::notify_watchdog();
            last_pet = Instant::now();
            last_ticks = s.ticks;
        }
        if last_log.elapsed() >= log_every {
            let snapshot = pipeline.snapshot();
            tracing::info!(
                "status: {}",
                snapshot.status_words(previous.as_ref(), colour)
            );
            previous = Some(snapshot);
            last_log = Instant::now();
        }
        hangup.log_if_received();
        if let Some(signal) = signals.received() {
            pipeline.request_stop(signal);
        }
        if ctl_stop.load(Ordering::Relaxed) {
            pipeline.request_stop("graspd ctl stop");
        }
        if let Some(why) = run_outcome::exit_on_fault(config.service.on_fault, &s) {
            pipeline.request_stop(&why);
        }
        if args
            .duration
            .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
        {
            pipeline.request_stop("--duration elapsed");
        }
        if failure.is_none()
            && let Some(stage) = pipeline.ended_stage()
        {
            tracing::error!("the {stage} thread ended unexpectedly; bringing the arm to rest");
            failure = Some(stage);
            pipeline.request_stop("a stage thread ended");
        }
    }
    service::notify_stopping();
    let end = pipeline.finish();
    if let Some(recorder) = recorder {
        super::common::finish_recorder(recorder);
    }
    let s = end.loop_stats;
    tracing::info!("status: {}", end.snapshot.status_line(previous.as_ref()));
    log_stats(&s);
    tracing::info!("summary: {}", shared.outcomes().describe());
    tracing::info!("summary: {}", run_outcome::loop_summary(&s));
    run_outcome::run_result(&end, failure)
}
