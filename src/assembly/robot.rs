//! The robot driver `robot.backend` names, for one use of the arm ([`RobotUse`]): the
//! simulated Panda, clocked and guided as that use needs, or the real Panda (feature
//! `hardware`), connected with that use's collision thresholds.
//!
//! | use | sim arm | Panda |
//! |---|---|---|
//! | `Task` (`graspd run`) | host-paced; `[sim.faults]` scripted when any | `[robot.franka.collision.task]` |
//! | `Teach` (`graspd teach`) | `sim.pacing`; guided by the `[teach.sim_hand]` person (required) | `…collision.teach` |
//! | `CalibrateRecord` | host-paced; guided by `[teach.sim_hand]` when it has waypoints | `…collision.calibrate_record` |
//!
//! The batch trials and arm scenarios build their sim arm with [`sim_robot`] (virtual
//! clock, the trial's seed).

use super::AssemblyError;
use crate::config::Config;
use crate::model::{JointVector, PandaModel};
use crate::robot::{
    GuidingPerson, Pacing, RobotBackend, RobotDriver, RobotUse, ScriptedFaults, SimRobot,
    SimRobotOptions,
};

/// How a sim arm differs from `[sim]` (`None`: as configured).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimArm {
    /// The clock it runs on.
    pub pacing: Option<Pacing>,
    /// The seed of its noise.
    pub seed: Option<u64>,
}

/// The simulated Panda of `[sim]` at `robot.home_q`, changed by `arm`.
pub fn sim_robot(config: &Config, model: &PandaModel, arm: SimArm) -> SimRobot {
    let home = JointVector::from(config.robot.home_q);
    let mut options = SimRobotOptions::from_config(&config.sim, home);
    if let Some(pacing) = arm.pacing {
        options.pacing = pacing;
    }
    if let Some(seed) = arm.seed {
        options.seed = seed;
    }
    SimRobot::new(model.clone(), options)
}

/// A driver and what its assembly noticed.
pub struct AssembledRobot {
    /// The driver.
    pub driver: Box<dyn RobotDriver>,
    /// Warnings for the log (the Panda's model disagreements).
    pub notes: Vec<String>,
    /// When the simulated person guiding the arm ends its path (s), if one guides it.
    pub guided_until_s: Option<f64>,
}

/// The key of the robot's instance lock: `sim`, or the Panda's address.
pub fn lock_key(config: &Config) -> &str {
    match config.robot.backend {
        RobotBackend::Sim => "sim",
        RobotBackend::Franka => config.robot.franka.address.as_str(),
    }
}

/// The driver `robot.backend` names, for `robot_use` (see the module doc).
pub fn robot_driver(
    config: &Config,
    model: &PandaModel,
    robot_use: RobotUse,
) -> Result<AssembledRobot, AssemblyError> {
    match config.robot.backend {
        RobotBackend::Sim => sim_driver(config, model, robot_use),
        RobotBackend::Franka => franka_driver(config, model, robot_use),
    }
}

fn sim_driver(
    config: &Config,
    model: &PandaModel,
    robot_use: RobotUse,
) -> Result<AssembledRobot, AssemblyError> {
    let assembled = |driver: Box<dyn RobotDriver>, guided_until_s| AssembledRobot {
        driver,
        notes: Vec::new(),
        guided_until_s,
    };
    Ok(match robot_use {
        RobotUse::Task => {
            // The daemon always runs in real time.
            let host = SimArm {
                pacing: Some(Pacing::Host),
                seed: None,
            };
            let sim = sim_robot(config, model, host);
            if config.sim.faults.any() {
                tracing::warn!(faults = ?config.sim.faults, "[sim.faults]: scripted robot faults");
                assembled(
                    Box::new(ScriptedFaults::new(sim, config.sim.faults.clone())),
                    None,
                )
            } else {
                assembled(Box::new(sim), None)
            }
        }
        RobotUse::Teach => {
            let person = GuidingPerson::new(config.teach.sim_hand.clone()).map_err(|source| {
                AssemblyError::Person {
                    why: "the sim needs a scripted path to teach",
                    source,
                }
            })?;
            let until = person.end_time();
            let mut robot = sim_robot(config, model, SimArm::default());
            robot.set_external_torque(Box::new(person));
            assembled(Box::new(robot), Some(until))
        }
        RobotUse::CalibrateRecord => {
            // A person guides the arm in real time.
            let host = SimArm {
                pacing: Some(Pacing::Host),
                seed: None,
            };
            let mut robot = sim_robot(config, model, host);
            let mut until = None;
            if !config.teach.sim_hand.waypoints.is_empty() {
                let person =
                    GuidingPerson::new(config.teach.sim_hand.clone()).map_err(|source| {
                        AssemblyError::Person {
                            why: "the scripted hand that guides the sim arm",
                            source,
                        }
                    })?;
                until = Some(person.end_time());
                robot.set_external_torque(Box::new(person));
            }
            assembled(Box::new(robot), until)
        }
    })
}

/// Connects to the real robot for `robot_use` (sets that use's collision thresholds, reads
/// its state and compares its model with ours; moves nothing until the control loop's
/// first command).
#[cfg(feature = "hardware")]
fn franka_driver(
    config: &Config,
    model: &PandaModel,
    robot_use: RobotUse,
) -> Result<AssembledRobot, AssemblyError> {
    let f = &config.robot.franka;
    let driver =
        crate::robot::franka::FrankaDriver::connect_for(f, model, config.robot.frame, robot_use)
            .map_err(|source| AssemblyError::Franka {
                address: f.address.clone(),
                source,
            })?;
    let notes = driver
        .model_disagreements()
        .iter()
        .map(ToString::to_string)
        .collect();
    Ok(AssembledRobot {
        driver: Box::new(driver),
        notes,
        guided_until_s: None,
    })
}

/// Without the `hardware` feature there is no Franka driver.
#[cfg(not(feature = "hardware"))]
fn franka_driver(
    _config: &Config,
    _model: &PandaModel,
    _robot_use: RobotUse,
) -> Result<AssembledRobot, AssemblyError> {
    Err(AssemblyError::NeedsHardware {
        key: "robot.backend",
        value: "franka",
        what: "; this binary has only the sim backend",
    })
}
