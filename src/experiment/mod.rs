//! Experiments on the simulator, on the virtual clock: the batch trials behind the
//! papers' tables and the arm-only scenarios.
//!
//! - [`trial`], [`batch`]: simulated pick-and-place trials on the virtual clock, run in
//!   parallel and aggregated (`graspd sim --scenario static|conveyor`);
//! - [`failure`]: why a trial failed (one named reason per failed trial);
//! - [`trace`]: the per-frame trace of a trial (`graspd sim --trace`);
//! - [`trial_recording`]: one trial recorded as MCAP (`graspd sim --record`);
//! - [`proportion`]: Wilson confidence intervals of success rates;
//! - [`arm_scenario`]: the arm-only scenarios of `graspd sim --scenario hold|step|follow`.

pub mod arm_scenario;
pub mod batch;
pub mod failure;
pub mod proportion;
pub mod trace;
pub mod trial;
pub mod trial_recording;
