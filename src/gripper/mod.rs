//! Grippers: the [`Gripper`] trait (driver.rs) and its backends — the simulated
//! hand ([`sim`], with a capture model), the Franka Hand (`franka_hand`) and the qb SoftHand
//! (`qb_softhand`, speaking [`qb_protocol`]), both feature `hardware`. The `[gripper]`
//! config section ([`GripperConfig`]) and the pure qb packet codec exist in every build.

mod config;
mod driver;
#[cfg(feature = "hardware")]
pub mod franka_hand;
pub mod qb_protocol;
#[cfg(feature = "hardware")]
pub mod qb_softhand;
pub mod sim;

pub use config::{FrankaHandConfig, GripperBackend, GripperConfig, QbSoftHandConfig};
pub use driver::{Gripper, GripperError, GripperState};
pub use sim::{Motion, SimGripper, SimGripperConfig};
