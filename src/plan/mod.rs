//! Task planning: what the arm should do, handed to the 1 kHz loop as Cartesian
//! targets through its wait-free handoff.
//!
//! - [`task`]: the planner contract ([`task::TaskPlanner`], its inputs and actions).
//! - [`pick_place`]: paper A's seven-step plan for static objects.
//! - [`conveyor`]: paper B's grasp of a moving object at a predicted meeting point.
//! - [`grasp_point`]: where the TCP grasps each object (the bowl by its rim).
//! - [`step_log`]: the steps both plans record (current step, records, abort reason).
//! - [`hand_wait`]: the plans' time limit on the hand's close and open (a stuck hand).
//! - [`segment`], [`moves`], [`stream`]: minimum-jerk segments, DMP rollouts, streaming.
//! - [`sequencer`]: one plan after the other (re-arming, the return after an abort);
//!   [`idle`]: the planner that does nothing.

mod config;
pub mod conveyor;
pub mod grasp_point;
pub mod hand_wait;
pub mod idle;
pub mod moves;
pub mod pick_place;
pub mod segment;
pub mod sequencer;
pub mod step_log;
pub mod stream;
pub mod task;

pub use config::{ObjectTaskConfig, TasksConfig};
