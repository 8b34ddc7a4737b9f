//! The robot: a driver trait mirroring the Franka Control Interface's torque
//! control ([`driver`]), and its backends: the rigid-body simulation ([`sim`]),
//! the real Panda (feature `hardware`, later), and fault-injecting wrappers used
//! by tests ([`fault`]).

pub mod driver;
pub mod fault;
pub mod sim;

pub use driver::{DriverError, Pacing, RobotDriver, RobotState};
pub use sim::{ExternalTorque, SimRobot, SimRobotOptions};
