//! The simulated world's dynamics: a table, a conveyor belt with paper B's
//! disturbance, objects spawned at random poses in configured regions, the object
//! attached to the hand after a successful grasp and released at the place location.
//!
//! The render description ([`crate::vision::sim::World`]) is a snapshot of this state,
//! so the sim cameras draw exactly what the arm grasps. [`perception`] is the fast
//! camera model of the batch simulation: it projects the object through both calibrated
//! cameras into boxes (with pixel noise, dropped frames and wrong detections) instead of
//! rendering and running the detector, which `graspd run` does.

pub mod config;
pub mod perception;
pub mod sim_world;

pub use config::{BeltConfig, PerceptionConfig, PlaceConfig, WorldConfig};
pub use perception::{PerceptionModel, PerceptionStats};
pub use sim_world::{GraspOutcome, SimWorld, TrialObject};
