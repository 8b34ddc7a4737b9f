//! Grippers: the [`Gripper`] trait (driver.rs) and its backends — the simulated
//! hand (sim, with the daemon issue), the Franka Hand and the qb SoftHand (feature
//! `hardware`).

mod driver;

pub use driver::{Gripper, GripperError, GripperState};
