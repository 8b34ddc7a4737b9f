//! Recordings: everything the daemon sees and does, in an MCAP file (the ROS 2 bag
//! format) that opens in Foxglove and PlotJuggler.
//!
//! - [`mcap`]: the file format (writer), from the public specification; no dependency.
//!   Chunks are not compressed (images are JPEG already).
//! - [`topics`]: the topics — Foxglove's well-known schemas (`foxglove.FrameTransforms`,
//!   `foxglove.SceneUpdate`, `foxglove.CompressedImage`, `foxglove.ImageAnnotations`,
//!   `foxglove.CameraCalibration`) and plain JSON series — built from the stages' plain data.
//! - [`replay`]: reading a recording back and summarizing it (`graspd replay`).
//!
//! Who samples what at which rate (`graspd run --record FILE`; the recorder thread of
//! `crate::pipeline::recorder`, never the 1 kHz loop):
//!
//! | topic | schema | rate |
//! |---|---|---|
//! | `/tf` | foxglove.FrameTransforms | 50 Hz (arm: `panda_link0…7`, `panda_hand`, `tcp`, `tcp_target`) + 1 Hz (cameras) |
//! | `/arm/tcp` | graspd.ArmTcp (measured vs desired TCP pose) | 100 Hz |
//! | `/arm/joints` | graspd.ArmJoints (q, q̇, commanded τ) | 100 Hz |
//! | `/control/loop` | graspd.ControlLoop (latency p50/p99/max, misses, mode) | 10 Hz |
//! | `/scene/arm` | foxglove.SceneUpdate (capsules locked to the link frames) | 1 Hz |
//! | `/scene/cameras` | foxglove.SceneUpdate (frustums) | 1 Hz |
//! | `/camera/<name>/calibration` | foxglove.CameraCalibration | 1 Hz |
//! | `/camera/<name>/image` | foxglove.CompressedImage (JPEG, quality 80) | 5 Hz per camera |
//! | `/camera/<name>/annotations` | foxglove.ImageAnnotations (boxes, class, score) | every detected frame pair (camera rate) |
//! | `/scene/objects` | foxglove.SceneUpdate (estimate, 3σ ellipsoid, 1 s prediction) | every tracker update (camera rate) |
//! | `/tracker/innovation` | graspd.TrackerInnovation | every measurement |
//! | `/scene/plan` | foxglove.SceneUpdate (meeting point, set-point trail) | 10 Hz |
//! | `/gripper/state` | graspd.Gripper (opening 0–1, moving, holding) | 50 Hz |
//! | `/task/events` | graspd.TaskEvent (task steps, pipeline events) | as they happen |

pub mod mcap;
pub mod replay;
pub mod topics;

pub use mcap::{McapError, McapWriter};
pub use replay::{ReadError, RecordingSummary, TopicSummary, summarize};
pub use topics::{ObjectView, TopicWriter};

/// `/tf` arm frames per second.
pub const ARM_FRAMES_HZ: f64 = 50.0;
/// `/arm/tcp` and `/arm/joints` samples per second.
pub const ARM_STATE_HZ: f64 = 100.0;
/// `/control/loop` samples per second.
pub const LOOP_STATS_HZ: f64 = 10.0;
/// Images per second and camera.
pub const IMAGE_HZ: f64 = 5.0;
/// `/scene/plan` updates per second.
pub const PLAN_HZ: f64 = 10.0;
/// `/gripper/state` samples per second.
pub const GRIPPER_HZ: f64 = 50.0;
/// `/scene/arm`, `/scene/cameras`, camera calibrations and frames per second.
pub const STATIC_HZ: f64 = 1.0;
