//! Task planning: what the arm should do, handed to the 1 kHz loop as Cartesian
//! targets through its wait-free handoff.
//!
//! - [`task`]: the planner contract ([`task::TaskPlanner`], its inputs and actions).
//! - [`pick_place`]: paper A's seven-step plan for static objects.
//! - [`conveyor`]: paper B's grasp of a moving object at a predicted meeting point.
//! - [`segment`], [`moves`], [`stream`]: minimum-jerk segments, DMP rollouts, streaming.
//! - [`trial`], [`batch`]: simulated trials on the virtual clock, run in parallel.
//! - [`arm_scenario`]: the arm-only scenarios of `graspd sim --scenario hold|step|follow`.

pub mod arm_scenario;
pub mod batch;
mod config;
pub mod conveyor;
pub mod moves;
pub mod pick_place;
pub mod segment;
pub mod stream;
pub mod task;
pub mod trial;

pub use config::{ObjectTaskConfig, TasksConfig};
