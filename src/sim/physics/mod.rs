//! Contact physics for the simulated grasp (issue 12): MuJoCo 3.17.0 steps the hand, the
//! object, the table and the belt every 1 ms, and contact alone decides whether the hand
//! holds the object.
//!
//! - [`engine`]: MuJoCo through a small C shim, opened with `dlopen` at run time.
//! - [`scene`]: the MJCF document of a trial (hand, object, table, belt, contact settings
//!   and the sources of every physical value).
//! - [`contact_world`]: steps the scene with the TCP pose and the finger command and
//!   reads the contacts (finger–object, hand–environment, the hand's wrench).
//! - [`arm_coupling`]: the hand's wrench as an external joint torque `Jᵀ w` of the
//!   simulated Panda.
//! - [`config`]: the `[world.objects.<class>]` section.
//!
//! Why MuJoCo: its soft-contact model with elliptic friction cones is the field's standard
//! for grasp simulation, and it builds in 15–20 s here (from the PyPI wheel) where the
//! pure-Rust rapier3d takes ~7.5 min (../shared/DEPENDENCIES.md).

pub mod arm_coupling;
pub mod config;
pub mod contact_world;
pub mod engine;
pub mod scene;

pub use arm_coupling::{ContactTorque, HandWrench};
pub use config::{ObjectPhysics, ObjectsConfig};
pub use contact_world::{ContactWorld, FingerCommand, GraspCheck, StepContacts};
pub use engine::{MUJOCO_VERSION, PhysicsError, Simulation};
pub use scene::{BeltBody, HandPhysics, ObjectBody, SceneSpec};
