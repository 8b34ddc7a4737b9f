//! Object detectors: boxes in pixels, a class and a score per object (SPEC §3).
//!
//! Backends behind one [`Detector`] trait:
//! - [`yolo::YoloDetector`]: a YOLOv5 or YOLOv8 ONNX export through ONNX Runtime
//!   (letterbox, confidence threshold, class filter, NMS, boxes mapped back);
//! - [`hsv::HsvDetector`]: per-class HSV thresholds and the largest connected blob per
//!   class (paper B's classical baseline).
//!
//! Boxes are in the frame's pixel coordinates (the image spans `[0, width] × [0, height]`).

pub mod hsv;
pub mod yolo;

use serde::Serialize;

use super::bbox::BoundingBox;
use super::config::{DetectorBackend, DetectorConfig};
use super::frame::{ImageFrame, PixelRegion};
use crate::object::ObjectClass;

/// One detected object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detection {
    /// Class name.
    pub class: String,
    /// Class index in the detector's class list.
    pub class_id: usize,
    /// Confidence in `[0, 1]`.
    pub score: f32,
    /// Box in pixels.
    #[serde(rename = "box")]
    pub bbox: BoundingBox,
}

/// Counters of what a detector threw away.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct DetectorStats {
    /// Frames processed.
    pub frames: u64,
    /// Frames refused (wrong format or size).
    pub bad_frames: u64,
    /// Raw boxes with a NaN or infinite coordinate or score.
    pub non_finite_boxes: u64,
    /// Raw boxes with zero or negative width or height, or outside the image.
    pub degenerate_boxes: u64,
}

/// Why a detector gave no boxes for a frame (or could not start).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DetectError {
    /// The frame's buffer does not match its header, or its format is not RGB8.
    #[error("frame from camera `{camera}` is unusable: {why}")]
    BadFrame {
        /// Camera name.
        camera: String,
        /// What is wrong.
        why: String,
    },
    /// The model file does not exist or cannot be read.
    #[error("YOLO model {path}: {why}; set detector.yolo.model to an ONNX export")]
    ModelMissing {
        /// The configured path.
        path: String,
        /// What the OS said.
        why: String,
    },
    /// The ONNX Runtime library could not be found or loaded.
    #[error(transparent)]
    Runtime(#[from] yolo::runtime::RuntimeError),
    /// The configured execution provider is not in the loaded library or failed to start
    /// (a configuration error: no detector fall-back applies).
    #[error(transparent)]
    ExecutionProvider(#[from] yolo::runtime::ProviderError),
    /// ONNX Runtime refused the model or failed to run it.
    #[error("ONNX Runtime, model {path}: {why}")]
    Inference {
        /// The model file.
        path: String,
        /// What ONNX Runtime said.
        why: String,
    },
    /// The model's input or output does not have a YOLO layout.
    #[error("model {path}: {why}")]
    UnexpectedShape {
        /// The model file.
        path: String,
        /// Which shape and what was expected.
        why: String,
    },
    /// The configuration cannot drive this detector.
    #[error("detector config: {0}")]
    Config(String),
}

/// A source of detections.
pub trait Detector: Send {
    /// Boxes of the objects in `frame`.
    fn detect(&mut self, frame: &ImageFrame) -> Result<Vec<Detection>, DetectError>;
    /// Boxes of the objects in `region` of `frame` (a region of interest around a
    /// tracked object), in the full frame's pixels, clipped to the region. The default
    /// detects on a copy of the region; detectors that can read the region in place
    /// (YOLO's letterbox) do so. A region that does not fit the frame is a bad frame.
    fn detect_region(
        &mut self,
        frame: &ImageFrame,
        region: &PixelRegion,
    ) -> Result<Vec<Detection>, DetectError> {
        check_region(frame, region)?;
        let crop = frame
            .crop(region)
            .ok_or_else(|| bad_region(frame, region))?;
        let (ox, oy) = (f64::from(region.x), f64::from(region.y));
        let mut dets = self.detect(&crop)?;
        for d in &mut dets {
            let b = d.bbox;
            d.bbox = BoundingBox::new(b.xmin + ox, b.ymin + oy, b.xmax + ox, b.ymax + oy);
        }
        Ok(dets)
    }
    /// Counters since start.
    fn stats(&self) -> DetectorStats;
    /// The detector's class names, in class-id order.
    fn class_names(&self) -> &[String];
}

/// The highest-scoring box per class among `detections` (classes by name, indexed by
/// [`ObjectClass::index`]; others and NaN scores ignored).
pub fn best_per_class(detections: &[Detection]) -> [Option<&Detection>; 3] {
    let mut best: [Option<&Detection>; 3] = [None; 3];
    for d in detections {
        let Some(class) = ObjectClass::ALL.iter().find(|c| c.name() == d.class) else {
            continue;
        };
        let slot = &mut best[class.index()];
        if slot.is_none_or(|b| d.score > b.score) && d.score.is_finite() {
            *slot = Some(d);
        }
    }
    best
}

/// Checks that a frame is RGB8 with a buffer of the size its header says.
pub fn check_frame(frame: &ImageFrame) -> Result<(), DetectError> {
    if frame.format != super::frame::PixelFormat::Rgb8 {
        return Err(DetectError::BadFrame {
            camera: frame.camera.clone(),
            why: format!("pixel format {:?}; RGB8 expected", frame.format),
        });
    }
    if !frame.is_consistent() {
        return Err(DetectError::BadFrame {
            camera: frame.camera.clone(),
            why: format!(
                "{} bytes for {}×{} RGB8",
                frame.data.len(),
                frame.width,
                frame.height
            ),
        });
    }
    Ok(())
}

/// Checks a frame ([`check_frame`]) and that `region` lies inside it.
pub fn check_region(frame: &ImageFrame, region: &PixelRegion) -> Result<(), DetectError> {
    check_frame(frame)?;
    if region.fits(frame.width, frame.height) {
        Ok(())
    } else {
        Err(bad_region(frame, region))
    }
}

fn bad_region(frame: &ImageFrame, region: &PixelRegion) -> DetectError {
    DetectError::BadFrame {
        camera: frame.camera.clone(),
        why: format!(
            "region {}×{} at ({}, {}) does not lie inside the {}×{} frame",
            region.width, region.height, region.x, region.y, frame.width, frame.height
        ),
    }
}

/// The detector the config asks for.
pub fn from_config(config: &DetectorConfig) -> Result<Box<dyn Detector>, DetectError> {
    Ok(match config.backend {
        DetectorBackend::Hsv => Box::new(hsv::HsvDetector::new(&config.hsv, &config.classes)?),
        DetectorBackend::Yolo => Box::new(yolo::YoloDetector::new(&config.yolo, &config.classes)?),
    })
}
