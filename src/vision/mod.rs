//! The vision stage: cameras, detectors and two-camera localization (SPEC §1–3).
//!
//! - [`camera`]: the calibrated pinhole model with OpenCV distortion (paper B eq. 29).
//! - [`capture`]: the [`Camera`] trait, the files backend and a reconnecting wrapper;
//!   the sim cameras live in the simulator's wing (`crate::sim::render`);
//!   [`v4l2`]: USB webcams through Video4Linux2 (the device part: feature `hardware`).
//! - [`localize`]: paper A's perpendicular method (eqs. 1–13) and calibrated
//!   two-view triangulation; [`localize::shape`]: the shape correction of the boxes.
//! - [`config`]: the `[[cameras]]`, `[capture]`, `[localization]` and `[detector]` sections.

pub mod bbox;
pub mod camera;
pub mod capture;
pub mod config;
pub mod detect;
pub mod frame;
pub mod image_io;
pub mod localize;
pub mod v4l2;

pub use bbox::BoundingBox;
pub use camera::{CameraModel, CameraModelError, Intrinsics};
pub use capture::{Camera, CameraError};
pub use detect::{DetectError, Detection, Detector};
pub use frame::{ImageFrame, PixelFormat, PixelRegion};
pub use localize::{Localization, LocalizeError, Localizer};
