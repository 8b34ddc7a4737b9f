//! Task planning: what the arm should do, handed to the 1 kHz loop as Cartesian
//! targets through its wait-free handoff.
//!
//! - [`arm_scenario`]: the arm-only scenarios of `graspd sim --scenario hold|step`.

pub mod arm_scenario;
