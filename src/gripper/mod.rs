//! Grippers: the [`Gripper`] trait (driver.rs) and its backends — the simulated
//! hand ([`sim`], with a capture model), the Franka Hand and the qb SoftHand (feature
//! `hardware`).

mod driver;
pub mod sim;

pub use driver::{Gripper, GripperError, GripperState};
pub use sim::{SimGripper, SimGripperConfig};
