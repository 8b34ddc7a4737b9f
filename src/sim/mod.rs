//! The simulator's wing: everything that stands in for the physical world when graspd
//! runs without hardware. Nothing outside `sim/`, `experiment/`, `pipeline/` and the CLI
//! imports it; it imports the stages (cameras' models, the gripper, the tracker's
//! observation type), never the other way round.
//!
//! - [`world`]: the world's description the renderer draws (table, belt, objects) and its
//!   dynamics ([`world::SimWorld`]: spawning, the belt, the grasp, the place location),
//!   with the `[world]` section;
//! - [`render`]: the ray-cast renderer of the sim cameras, random labelled scenes, and
//!   [`render::SimCamera`], the camera backend over a shared world;
//! - [`camera_model`]: the batch trials' fast camera model (boxes by projection through
//!   each trial's true cameras, instead of rendering and detecting), with
//!   [`camera_error`] (calibration error, fitted detector box errors, dropouts in bursts,
//!   latency and stamp jitter) and [`occlusion`] (the arm's and hand's capsules);
//! - [`physics`]: contact physics (MuJoCo) of the hand, the objects, the table and the
//!   belt: contact alone decides the grasp;
//! - [`belt_disturbance`]: paper B's nonlinear belt disturbance, drawn per trial;
//! - [`world_thread`]: the daemon's simulated world (snapshots for the sim cameras, the
//!   shared sim gripper);
//! - [`belt_track`]: synthetic belt tracks of `graspd track-gen` (paper B §5.4–5.8).
//!
//! The sim backends of the hardware traits stay beside their traits:
//! `robot/sim.rs` (the rigid-body arm), `robot/sim_person.rs` (the person guiding the arm
//! in teach mode), `gripper/sim.rs` (the hand).

pub mod belt_disturbance;
pub mod belt_track;
pub mod camera_error;
pub mod camera_model;
pub mod occlusion;
pub mod physics;
pub mod render;
pub mod world;
pub mod world_thread;
