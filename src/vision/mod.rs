//! The vision stage: cameras, detectors and two-camera localization (SPEC §1–3).
//!
//! - [`camera`]: the calibrated pinhole model with OpenCV distortion (paper B eq. 29).
//! - [`localize`]: paper A's perpendicular method (eqs. 1–13) and calibrated
//!   two-view triangulation.
//! - [`config`]: the `[[cameras]]`, `[capture]`, `[localization]` and `[detector]` sections.

pub mod bbox;
pub mod camera;
pub mod config;
pub mod localize;

pub use bbox::BoundingBox;
pub use camera::{CameraModel, CameraModelError};
pub use localize::{Localization, LocalizeError, Localizer};
