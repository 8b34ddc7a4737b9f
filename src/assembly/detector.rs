//! The detector `[detector]` names, or the HSV colour detector when the YOLO model or its
//! runtime is missing and `pipeline.detector_fallback = "hsv"`.

use crate::config::Config;
use crate::pipeline::config::DetectorFallback;
use crate::vision::config::DetectorBackend;
use crate::vision::detect::{self, hsv::HsvDetector};
use crate::vision::{DetectError, Detector};

/// The detector `[detector]` names, without a fallback (the batch trials' `--fidelity
/// render` stops when it cannot start).
pub fn configured_detector(config: &Config) -> Result<Box<dyn Detector>, DetectError> {
    detect::from_config(&config.detector)
}

/// The configured detector, or the HSV detector when the YOLO model or runtime is missing
/// and `pipeline.detector_fallback = "hsv"`; the second value says why it fell back.
pub fn detector_from_config(
    config: &Config,
) -> Result<(Box<dyn Detector>, Option<String>), DetectError> {
    match configured_detector(config) {
        Ok(d) => Ok((d, None)),
        Err(e @ (DetectError::ModelMissing { .. } | DetectError::Runtime(_)))
            if config.detector.backend == DetectorBackend::Yolo
                && config.pipeline.detector_fallback == DetectorFallback::Hsv
                && !config.detector.hsv.is_empty() =>
        {
            let hsv = HsvDetector::new(&config.detector.hsv, &config.detector.classes)?;
            Ok((
                Box::new(hsv),
                Some(format!(
                    "{e}; using the [[detector.hsv]] colour detector instead \
                     (pipeline.detector_fallback = \"hsv\")"
                )),
            ))
        }
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_yolo_model_falls_back_to_hsv_unless_told_not_to() {
        let mut config = Config::embedded_sim().expect("sim");
        config.detector.backend = DetectorBackend::Yolo;
        config.detector.yolo.model = "/nonexistent/graspd/model.onnx".into();
        let (d, why) = detector_from_config(&config).expect("fallback");
        assert!(
            why.expect("a reason")
                .contains("/nonexistent/graspd/model.onnx")
        );
        assert_eq!(d.class_names().len(), 3);
        config.pipeline.detector_fallback = DetectorFallback::None;
        assert!(matches!(
            detector_from_config(&config),
            Err(DetectError::ModelMissing { .. })
        ));
    }
}
