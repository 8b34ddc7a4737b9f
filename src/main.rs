//! `graspd`: the command-line edge of the daemon. Typed library errors become
//! `anyhow` reports here, printed as `error: …` with a non-zero exit.

mod cli;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "graspd",
    version,
    about = "See an object with two cameras and pick it up with a Franka Panda"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a config file and print the effective configuration.
    CheckConfig(cli::check_config::CheckConfigArgs),
    /// Evaluate the Panda model at a joint configuration (JSON on stdout).
    Model(cli::model::ModelArgs),
    /// Run a simulated scenario (default: the arm steps its target 10 cm / 30°).
    Sim(cli::sim::SimArgs),
    /// Run the daemon (as the systemd service does) until SIGTERM; the exit status says why
    /// it ended (0 requested stop, 3 safety stop, 4 robot fault, 5 missed deadlines, …).
    Run(cli::run::RunArgs),
    /// Talk to a running `graspd run`: status, pause, resume, stop, recover, set, get.
    Ctl(cli::ctl::CtlArgs),
    /// Summarize a recording (`run --record`, `sim --record`): duration, topics, message
    /// counts and rates, task events.
    Replay(cli::replay::ReplayArgs),
    /// Learn a DMP from a demonstration and write a rollout (CSV, JSON summary).
    Dmp(cli::dmp::DmpArgs),
    /// Teach mode: make the arm compliant and record a demonstration.
    Teach(cli::teach::TeachArgs),
    /// Object position from a top-camera box and a side-camera box (JSON on stdout).
    Localize(cli::localize::LocalizeArgs),
    /// Round-trip localization errors of both methods in the config's rig (Markdown table).
    LocalizeEval(cli::localize::LocalizeEvalArgs),
    /// Render the simulated world through the configured cameras (images, labelled data sets).
    Render(cli::render::RenderArgs),
    /// Measure the detector's box errors on renders; print the batch camera model's fit.
    SimFitBoxes(cli::sim_fit_boxes::SimFitBoxesArgs),
    /// Detect objects in image files with the configured detector (JSON lines).
    Detect(cli::detect::DetectArgs),
    /// Replay a track CSV through a filter, or compare every filter (paper B Table 2).
    Track(cli::track::TrackArgs),
    /// Write a simulated conveyor-belt track CSV (t,x,y,true_x,true_y).
    TrackGen(cli::track_gen::TrackGenArgs),
    /// Pre-flight checks before the first motion (host, network, robot, cameras, hand,
    /// detector): PASS / WARN / FAIL lines with fixes; non-zero exit on any failure.
    Doctor(cli::doctor::DoctorArgs),
    /// Calibrate a camera with a checkerboard (intrinsics), or render a sim data set.
    #[command(subcommand)]
    Calibrate(cli::calibrate::CalibrateCommand),
}

/// Output into a closed pipe (`graspd localize-eval | head`) ends the process quietly, as
/// for any Unix filter: the default SIGPIPE action (death by the signal, status 141 in a
/// shell) instead of Rust's ignored SIGPIPE, which turns the next `println!` into a
/// "failed printing to stdout" panic. Not for the commands that move the arm (`run`,
/// `teach`, `calibrate record`): there a closed pipe must not skip the rest path; their
/// writes get `EPIPE` as an error instead.
fn restore_default_sigpipe() {
    // SAFETY: `signal` with SIG_DFL is async-signal-safe and done before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let moves_the_arm = matches!(
        cli.command,
        Command::Run(_)
            | Command::Teach(_)
            | Command::Calibrate(cli::calibrate::CalibrateCommand::Record(_))
    );
    if !moves_the_arm {
        restore_default_sigpipe();
    }
    let result = match cli.command {
        Command::CheckConfig(args) => cli::check_config::run(&args),
        Command::Model(args) => cli::model::run(&args),
        Command::Sim(args) => cli::sim::run(&args),
        Command::Run(args) => cli::run::run(&args),
        Command::Ctl(args) => cli::ctl::run(&args),
        Command::Replay(args) => cli::replay::run(&args),
        Command::Dmp(args) => cli::dmp::run(&args),
        Command::Teach(args) => cli::teach::run(&args),
        Command::Localize(args) => cli::localize::run(&args),
        Command::LocalizeEval(args) => cli::localize::run_eval(&args),
        Command::Render(args) => cli::render::run(&args),
        Command::SimFitBoxes(args) => cli::sim_fit_boxes::run(&args),
        Command::Detect(args) => cli::detect::run(&args),
        Command::Track(args) => cli::track::run(&args),
        Command::TrackGen(args) => cli::track_gen::run(&args),
        Command::Calibrate(command) => cli::calibrate::run(&command),
        Command::Doctor(args) => cli::doctor::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // `graspd run` says what happened through its exit status (service::exit_code).
            let code = e
                .chain()
                .find_map(|c| c.downcast_ref::<graspd::service::exit_code::ExitWith>())
                .map_or(graspd::service::exit_code::STARTUP_ERROR, |x| x.code);
            ExitCode::from(code)
        }
    }
}
