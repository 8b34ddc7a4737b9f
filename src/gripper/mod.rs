//! Grippers: the [`Gripper`] trait (gripper.rs) and its backends — the simulated
//! hand (sim, with the daemon issue), the Franka Hand and the qb SoftHand (feature
//! `hardware`).

mod gripper;

pub use gripper::{Gripper, GripperError, GripperState};
