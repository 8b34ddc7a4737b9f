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
    /// Replay a track CSV through a filter, or compare every filter (paper B Table 2).
    Track(cli::track::TrackArgs),
    /// Write a simulated conveyor-belt track CSV (t,x,y,true_x,true_y).
    TrackGen(cli::track_gen::TrackGenArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::CheckConfig(args) => cli::check_config::run(&args),
        Command::Model(args) => cli::model::run(&args),
        Command::Track(args) => cli::track::run(&args),
        Command::TrackGen(args) => cli::track_gen::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
