//! `graspd sim`: simulated scenarios on the simulated robot.

use std::path::PathBuf;

use anyhow::Result;
use graspd::config::SimPacing;
use graspd::experiment::arm_scenario::{
    ArmScenario, ArmScenarioReport, SETTLE_AFTER_S, run_arm_scenario,
};

use super::common::{load_config, load_model};

/// Scenario names of `--scenario`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ScenarioArg {
    /// Pick-and-place of static objects (paper A).
    Static,
    /// Grasping objects off the conveyor belt (paper B).
    Conveyor,
    /// Static, then conveyor.
    All,
    /// The arm holds its start pose.
    Hold,
    /// The target steps 10 cm and 30°; reports settling.
    Step,
    /// The arm follows a DMP rollout of `--demo` (difference mode, from its start pose).
    Follow,
}

/// Values of `--fidelity`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FidelityArg {
    /// The fitted camera model: boxes projected through the true cameras (fast).
    Model,
    /// Both cameras rendered each frame with the arm and hand, boxes from the configured detector.
    Render,
}

/// Arguments of `graspd sim`.
#[derive(clap::Args)]
pub struct SimArgs {
    /// Config file (default: the embedded config/sim.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Which scenario.
    #[arg(long, value_enum, default_value = "all")]
    pub scenario: ScenarioArg,
    /// Objects, comma-separated (orange, bottle, bowl). Default: orange,bottle for static, bowl for conveyor.
    #[arg(long, value_delimiter = ',')]
    pub objects: Option<Vec<String>>,
    /// Belt speeds (m/s), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.02,0.06,0.10,0.14",
        allow_negative_numbers = true
    )]
    pub speeds: Vec<f64>,
    /// Tracking filters for the conveyor, comma-separated (pf, pf-paper, kf, kf-lf, fir, avg, median, linfit).
    #[arg(long, value_delimiter = ',', default_value = "pf")]
    pub filters: Vec<String>,
    /// Trials per object (static) and per object × speed × filter (conveyor).
    #[arg(long, default_value_t = 5)]
    pub trials: usize,
    /// Seed of the first trial (trial k uses seed + k).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write plots here: the first trial's end-effector profile, success rate vs belt speed.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Simulated duration of the hold/step scenarios (s).
    #[arg(long, default_value_t = 4.0, allow_negative_numbers = true)]
    pub duration: f64,
    /// Pace the simulation in real time (1 kHz wall clock) instead of a virtual clock.
    #[arg(long)]
    pub realtime: bool,
    /// Write one CSV per trial here (`trial_NNNN.csv`: the object, the estimate, the TCP,
    /// the fingers, the cameras that saw the object and the task step, per camera frame).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Where the batch trials' boxes come from: `model` (the fitted camera model) or
    /// `render` (render both cameras each frame and run the configured detector; slow).
    #[arg(long, value_enum, default_value = "model")]
    pub fidelity: FidelityArg,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Demonstration for `--scenario follow` (default: models/demos/orange_pick.csv).
    #[arg(long)]
    pub demo: Option<PathBuf>,
    /// Record one trial of the batch (the first, or `--trial N`) into this MCAP file: the
    /// arm, the object and its estimate, the plan, the hand (`graspd replay FILE`).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Which trial `--record` records (0 = the first, in the order of the batch).
    #[arg(long, value_name = "N", default_value_t = 0, requires = "record")]
    pub trial: usize,
}

fn print_table(r: &ArmScenarioReport) {
    println!("scenario            {:?}", r.scenario);
    println!(
        "simulated time      {:.3} s ({} ticks)",
        r.duration_s, r.ticks
    );
    println!(
        "final error         {:.3} mm, {:.5} rad",
        r.final_position_error_m * 1e3,
        r.final_orientation_error_rad
    );
    println!("max error           {:.3} mm", r.max_position_error_m * 1e3);
    match r.settling_time_s {
        Some(t) => println!("settling time       {t:.3} s (to 1 mm / 0.01 rad)"),
        None => println!("settling time       not settled (to 1 mm / 0.01 rad)"),
    }
    println!("deadline misses     {}", r.deadline_misses);
    println!(
        "loop latency        p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        r.latency_us[0], r.latency_us[1], r.latency_us[2]
    );
    println!(
        "compute per tick    p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        r.compute_us[0], r.compute_us[1], r.compute_us[2]
    );
    println!(
        "torque clamps       {}   rate-limited {}",
        r.torque_clamps, r.rate_limited
    );
    println!(
        "final mode          {}{}",
        r.final_mode,
        r.rest_reason
            .as_ref()
            .map_or(String::new(), |w| format!(" ({w})"))
    );
}

fn follow(
    args: &SimArgs,
    config: &graspd::config::Config,
    model: graspd::model::PandaModel,
) -> Result<()> {
    if args.realtime {
        anyhow::bail!("--scenario follow runs on the virtual clock; leave out --realtime");
    }
    let path = args
        .demo
        .clone()
        .unwrap_or_else(|| PathBuf::from("models/demos/orange_pick.csv"));
    let demo = graspd::motion::demo::Demonstration::load(&path)?;
    let r = graspd::experiment::arm_scenario::run_follow_scenario(config, model, &demo)?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("scenario            Follow ({})", path.display());
        println!(
            "rollout             {} samples, {:.3} s",
            r.samples, r.duration_s
        );
        println!(
            "tracking error      rms {:.3} mm, max {:.3} mm, max {:.4} rad",
            r.rms_tracking_error_m * 1e3,
            r.max_tracking_error_m * 1e3,
            r.max_orientation_error_rad
        );
        println!(
            "goal error          {:.3} mm, {:.4} rad ({SETTLE_AFTER_S} s after the end)",
            r.final_goal_error_m * 1e3,
            r.final_goal_error_rad
        );
        println!(
            "final mode          {}{}",
            r.final_mode,
            r.rest_reason
                .as_ref()
                .map_or(String::new(), |w| format!(" ({w})"))
        );
    }
    if let Some(reason) = r.rest_reason {
        anyhow::bail!("the loop brought the arm to rest: {reason}");
    }
    Ok(())
}

/// Runs the scenario and prints its report.
pub fn run(args: &SimArgs) -> Result<()> {
    let mut config = load_config(args.config.as_deref())?;
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 3600.0) {
        anyhow::bail!(
            "--duration {} is not allowed: give seconds, more than 0 and at most 3600",
            args.duration
        );
    }
    if args.realtime {
        config.sim.pacing = SimPacing::Realtime;
    }
    graspd::service::init_logging(&config.service.log_level);
    let model = load_model(&config)?;
    if args.record.is_some()
        && !matches!(
            args.scenario,
            ScenarioArg::Static | ScenarioArg::Conveyor | ScenarioArg::All
        )
    {
        anyhow::bail!(
            "--record records a batch trial: use --scenario static, conveyor or all \
             (graspd run --record records the daemon)"
        );
    }
    if args.fidelity == FidelityArg::Render
        && !matches!(
            args.scenario,
            ScenarioArg::Static | ScenarioArg::Conveyor | ScenarioArg::All
        )
    {
        anyhow::bail!(
            "--fidelity render applies to the batch trials: use --scenario static, conveyor or all"
        );
    }
    let scenario = match args.scenario {
        ScenarioArg::Hold => ArmScenario::Hold,
        ScenarioArg::Step => ArmScenario::Step,
        ScenarioArg::Follow => return follow(args, &config, model),
        ScenarioArg::Static | ScenarioArg::Conveyor | ScenarioArg::All => {
            return super::sim_batch::run(args, &config, &model);
        }
    };
    let report = run_arm_scenario(&config, model, scenario, args.duration)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_table(&report);
    }
    if report.rest_reason.is_some() {
        anyhow::bail!(
            "the loop brought the arm to rest: {}",
            report.rest_reason.unwrap_or_default()
        );
    }
    Ok(())
}
