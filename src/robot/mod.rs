//! The robot: a driver trait mirroring the Franka Control Interface's torque
//! control ([`driver`]), and its backends: the rigid-body simulation ([`sim`]),
//! the real Panda through franka-rs (`franka`, feature `hardware`; its config section
//! [`franka_config`] exists in every build), the start-up comparison of the robot's model
//! with ours ([`model_check`]), fault-injecting wrappers used by tests ([`fault`]) and the
//! sim's scripted faults of `[sim.faults]` ([`sim_faults`]).

pub mod config;
pub mod driver;
pub mod fault;
#[cfg(feature = "hardware")]
pub mod franka;
pub mod franka_config;
pub mod model_check;
pub mod sim;
pub mod sim_faults;
pub mod sim_person;

pub use config::{RobotBackend, RobotConfig, SimConfig, SimPacing};
pub use driver::{DriverError, PERIOD_S, Pacing, RobotDriver, RobotState};
pub use franka_config::{
    CollisionBehavior, CollisionThresholds, FciVersionChoice, FrankaConfig, FrankaRealtime,
    RobotUse,
};
pub use sim::{ExternalTorque, SimRobot, SimRobotOptions};
pub use sim_faults::{ScriptedFaults, SimFaultsConfig};
pub use sim_person::{GuidingPerson, GuidingPersonConfig, GuidingPersonError};
