//! Task planning: what the arm should do, handed to the 1 kHz loop as Cartesian
//! targets through its wait-free handoff.
//!
//! - [`arm_scenario`]: the arm-only scenarios of `graspd sim --scenario hold|step|follow`.
//! - [`task`]: the planner contract ([`task::TaskPlanner`], its inputs and actions).
//! - [`stream`]: streaming a precomputed trajectory to the loop as pose + twist points.

pub mod arm_scenario;
pub mod stream;
pub mod task;
