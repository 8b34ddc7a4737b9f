//! The configuration schema: the file's sections, each the type of the stage it
//! configures (`[control]` is [`crate::control::config`], `[tracking]`
//! [`crate::estimate::TrackingConfig`], …), re-exported here. Every struct has
//! `deny_unknown_fields` and a `Default` equal to the papers' values (paper A §3.4 for
//! the impedance gains).

use serde::{Deserialize, Serialize};

pub use crate::control::config::{
    ControlConfig, ImpedanceConfig, RealtimeConfig, SafetyConfig, SimMissPolicy,
};
pub use crate::robot::config::{RobotBackend, RobotConfig, SimConfig, SimPacing};
pub use crate::service::config::{OnFault, ServiceConfig};
use crate::vision::config::{CameraConfig, CaptureConfig, DetectorConfig, LocalizationConfig};

/// The whole configuration of one `graspd` process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Which robot, and its start posture.
    pub robot: RobotConfig,
    /// The 1 kHz loop: impedance gains, safety limits, real-time settings.
    pub control: ControlConfig,
    /// The simulated robot.
    pub sim: SimConfig,
    /// Logging and statistics of the daemon.
    pub service: ServiceConfig,
    /// Dynamic Movement Primitives (paper A §3.5).
    #[serde(default)]
    pub motion: crate::motion::MotionConfig,
    /// Teach mode: compliant gains, and the sim's scripted guiding hand.
    pub teach: crate::motion::teach::TeachConfig,
    /// `[[cameras]]`: intrinsics and pose of each camera (first = top, second = side).
    pub cameras: Vec<CameraConfig>,
    /// Where frames come from.
    pub capture: CaptureConfig,
    /// Two-camera localization.
    pub localization: LocalizationConfig,
    /// Object detection.
    pub detector: DetectorConfig,
    /// The hand: sim, Franka Hand or qb SoftHand.
    #[serde(default)]
    pub gripper: crate::gripper::GripperConfig,
    /// The simulated world: table, belt, spawn regions, place locations, batch camera model.
    #[serde(default)]
    pub world: crate::sim::world::WorldConfig,
    /// The pick-and-place tasks.
    #[serde(default)]
    pub tasks: crate::plan::TasksConfig,
    /// Tracking and prediction of moving objects (paper B §4).
    #[serde(default)]
    pub tracking: crate::estimate::TrackingConfig,
    /// Placement (core, SCHED_FIFO priority) of the pipeline's stage threads.
    #[serde(default)]
    pub threads: crate::pipeline::ThreadsConfig,
    /// Rates, queues and time limits of the daemon's pipeline.
    #[serde(default)]
    pub pipeline: crate::pipeline::PipelineConfig,
}
