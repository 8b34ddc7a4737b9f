//! `graspd teach --config FILE --out DEMO.csv [--duration S]`: kinesthetic teaching.
//! The arm goes compliant and the TCP pose is recorded at the control rate until the
//! duration ends or SIGINT; in the sim, the `[teach.sim_hand]` path guides the arm.

use std::path::PathBuf;

use anyhow::{Context, Result};
use graspd::assembly::{self, AssemblyError};
use graspd::motion::teach::{record_demonstration, utc_date};
use graspd::robot::{RobotBackend, RobotUse};

use super::common::{load_config, load_model};

/// Arguments of `graspd teach`.
#[derive(clap::Args)]
pub struct TeachArgs {
    /// Config file (`[teach]`, and `[teach.sim_hand]` for the sim).
    #[arg(long)]
    pub config: PathBuf,
    /// Demonstration file to write (CSV `t,x,y,z,qx,qy,qz,qw`).
    #[arg(long)]
    pub out: PathBuf,
    /// Recording length (s, 1 ms to a day). Default: the sim hand's path + 0.5 s in the
    /// sim; until SIGINT on a robot.
    #[arg(long, value_name = "S", value_parser = graspd::bounds::flag::<f64>(TEACH_DURATION_S))]
    pub duration: Option<f64>,
}

/// `teach --duration`: 1 ms to a day.
pub const TEACH_DURATION_S: graspd::bounds::Bounds =
    graspd::bounds::Bounds::new(0.001, 86_400.0, "s");

/// Records and writes the demonstration.
pub fn run(args: &TeachArgs) -> Result<()> {
    // SIGHUP is ignored (the arm is compliant and recording; see service::hangup).
    let _hangup =
        graspd::service::hangup::Hangup::install().context("installing the SIGHUP handler")?;
    let config = load_config(Some(&args.config))?;
    graspd::service::init_logging(&config.service.log_level);
    // The real robot is driven by one process at a time (the sim arm is this process's own).
    let _robot_lock = (config.robot.backend == RobotBackend::Franka)
        .then(|| super::run::lock_robot(&config))
        .transpose()?;
    let model = load_model(&config)?;
    let stop = graspd::service::stop_flag().context("installing the SIGINT handler")?;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let mut metadata = vec![
        format!("robot: panda ({})", config.robot.backend.name()),
        format!("frame: {} in panda_link0", config.robot.frame.as_str()),
        "rate: 1000 Hz".to_string(),
        format!("date: {}", utc_date(now)),
    ];
    metadata.push(format!(
        "made by: graspd teach --config {} --out {}",
        args.config.display(),
        args.out.display()
    ));
    let robot = assembly::robot_driver(&config, &model, RobotUse::Teach).map_err(|e| {
        let person = matches!(e, AssemblyError::Person { .. });
        let e = anyhow::Error::new(e);
        if person {
            e.context(format!("in {}", args.config.display()))
        } else {
            e
        }
    })?;
    for note in &robot.notes {
        eprintln!("warning: {note}");
    }
    // The sim: the guiding person's path and half a second; a person at the Panda: until
    // SIGINT or `teach.max_duration_s`.
    let duration = args.duration.unwrap_or(
        robot
            .guided_until_s
            .map_or(config.teach.max_duration_s, |end| end + 0.5),
    );
    let demo = record_demonstration(
        config.teach_setup(),
        model,
        robot.driver,
        duration,
        stop,
        metadata,
    )?;
    demo.save(&args.out)?;
    let start = demo.start();
    let end = demo.end();
    println!(
        "{}",
        serde_json::json!({
            "samples": demo.samples().len(),
            "duration_s": demo.duration(),
            "displacement_m": (end.position - start.position).norm(),
            "rotation_rad": start.orientation.angle_to(&end.orientation),
            "out": args.out.display().to_string(),
        })
    );
    Ok(())
}
