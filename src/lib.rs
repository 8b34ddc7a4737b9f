//! graspd: see an object with two cheap cameras and pick it up with a Franka Emika Panda,
//! also off a moving conveyor belt.
//!
//! The pipeline, one folder a stage:
//! camera capture → detection ([`vision`]) → localization and tracking ([`estimate`]) →
//! task planning ([`plan`]) with movement primitives ([`motion`]) → the 1 kHz Cartesian
//! impedance loop ([`control`]) → the robot ([`robot`]), real or simulated.
//! [`model`] holds the Panda's rigid-body model, [`config`] the TOML schema,
//! [`service`] the systemd integration, [`calibrate`] the camera calibration.
//! [`pipeline`] runs the stages as threads; [`object`] holds the domain types every
//! stage shares; [`sim`] is the simulator's wing (world, sim cameras, batch camera
//! model); [`experiment`] the batch trials and arm scenarios on the virtual clock;
//! [`assembly`] builds the configured driver, hand, cameras and detector for all of them.

pub mod assembly;
pub mod bounds;
pub mod calibrate;
pub mod config;
pub mod control;
pub mod estimate;
pub mod experiment;
pub mod gripper;
pub mod model;
pub mod motion;
pub mod object;
pub mod pipeline;
pub mod plan;
pub mod problem;
pub mod record;
pub mod robot;
pub mod service;
pub mod sim;
pub mod vision;
