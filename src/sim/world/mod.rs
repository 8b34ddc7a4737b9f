//! The simulated world: its description ([`description`]: table, belt, objects; plain
//! data the sim cameras' renderer draws) and its dynamics ([`sim_world`]: a table, a
//! conveyor belt with paper B's disturbance, objects spawned at random poses in
//! configured regions, all in contact physics ([`crate::sim::physics`]): the hand holds
//! the object only while its fingers do), configured by `[world]` ([`config`]).
//!
//! The render description ([`World`]) is a snapshot of [`SimWorld`]'s state, so the sim
//! cameras draw exactly what the arm grasps.

pub mod config;
pub mod description;
pub mod sim_world;

pub use config::{BeltConfig, PerceptionConfig, PlaceConfig, WorldConfig};
pub use description::{Belt, PartShape, RobotPart, SimObject, Table, World};
pub use sim_world::{
    GraspOutcome, SimWorld, TrialObject, WorldFailure, empty_render_world, place_location,
};
