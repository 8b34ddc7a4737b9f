//! Movement primitives learned from demonstration (paper A §3.5–3.6, SPEC §6).
//!
//! A demonstration ([`demo`]) is a CSV of timed end-effector poses recorded by a
//! person guiding the compliant arm. From one demonstration a [`CartesianDmp`] is
//! learned: a discrete DMP for the three position coordinates ([`dmp`], paper A
//! eqs. 18–23 with the typo of eq. 23 corrected) and a unit-quaternion DMP for the
//! orientation ([`quaternion_dmp`], Ude et al. 2014). A rollout is generated either
//! towards an explicit goal or with the difference-based rule of paper A eq. 24
//! (start at the arm's current pose, goal = current pose + the demonstrated
//! displacement) — see [`cartesian`]. The rollout is precomputed into a fixed
//! buffer before the motion starts and read by the 1 kHz loop without allocation
//! ([`rollout`], where the choice is explained).
//!
//! Units: seconds, metres, radians; poses in the robot base frame, TCP frame.
//!
//! ```
//! use graspd::motion::{CartesianDmp, Goal, MotionConfig, RolloutSpec, synthetic};
//! use nalgebra::{UnitQuaternion, Vector3};
//!
//! // A 10 cm move with a 45° turn over 2 s, sampled at 1 kHz.
//! let demo = synthetic::min_jerk_demo(&synthetic::DemoShape::default());
//! let dmp = CartesianDmp::learn(&demo, &MotionConfig::default()).unwrap();
//! // Replay the demonstrated displacement from another pose (paper A eq. 24).
//! let start = graspd::motion::Pose::new(
//!     Vector3::new(0.4, 0.1, 0.3),
//!     UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
//! );
//! let trajectory = dmp
//!     .rollout(&RolloutSpec { start, goal: Goal::Difference, duration_s: None, dt_s: 0.001 })
//!     .unwrap();
//! let (p_end, _q_end) = trajectory.sample(10.0); // clamped to the final pose
//! assert!((p_end - trajectory.goal().position).norm() < 5e-4);
//! ```

pub mod cartesian;
pub mod demo;
pub mod dmp;
pub mod quaternion_dmp;
pub mod rollout;
pub mod synthetic;
pub mod teach;

pub use cartesian::{CartesianDmp, CartesianStepper, Goal, Pose, RolloutSpec};
pub use demo::{DemoError, DemoRecorder, DemoSample, Demonstration};
pub use dmp::{LearnError, MotionConfig, PositionDmp};
pub use quaternion_dmp::QuaternionDmp;
pub use rollout::{CartesianTrajectory, RolloutError};
