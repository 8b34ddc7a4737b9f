//! The one place that builds the configured parts: the robot driver ([`robot`]: sim or
//! Panda, for the use at hand), the hardware hand ([`gripper`]), the cameras
//! ([`cameras`]: sim, files, V4L2), the detector ([`detector`]: the configured one or the
//! HSV fallback), the task planner `pipeline.planner` names ([`planner`]) and the daemon's
//! [`crate::pipeline::PipelineParts`] around them ([`parts`]). `graspd run`, `teach`, `calibrate record`, `doctor` and the batch trials
//! call it; the CLI files only parse arguments and report.

pub mod cameras;
pub mod detector;
pub mod gripper;
pub mod parts;
pub mod planner;
pub mod robot;

pub use detector::detector_from_config;
pub use gripper::hardware_gripper;
pub use parts::{parts_from_config, parts_with_gripper};
pub use robot::{AssembledRobot, SimArm, lock_key, robot_driver, sim_robot};

/// Why a part could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AssemblyError {
    /// The Panda did not answer or refused.
    #[cfg(feature = "hardware")]
    #[error("connecting to the robot (robot.franka.address = {address})")]
    Franka {
        /// `robot.franka.address`.
        address: String,
        /// What went wrong.
        #[source]
        source: crate::robot::franka::FrankaConnectError,
    },
    /// The configuration names hardware this build has no driver for.
    #[error(
        "{key} = \"{value}\" needs a build with the `hardware` feature \
         (cargo build --release --features hardware){what}"
    )]
    NeedsHardware {
        /// Dotted key.
        key: &'static str,
        /// Its value.
        value: &'static str,
        /// What this build can do instead.
        what: &'static str,
    },
    /// The simulated person guiding the arm (`[teach.sim_hand]`) is not usable.
    #[error("[teach.sim_hand]: {why}")]
    Person {
        /// What it is needed for.
        why: &'static str,
        /// What is wrong with it.
        #[source]
        source: crate::robot::GuidingPersonError,
    },
    /// The hardware hand could not be reached.
    #[error("{what}")]
    Gripper {
        /// What was tried.
        what: &'static str,
        /// What went wrong.
        #[source]
        source: crate::gripper::GripperError,
    },
}
