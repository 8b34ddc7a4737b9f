//! Sections of the stages parsed and validated through the whole file schema: errors
//! name the file, the line and the dotted key.

use std::path::PathBuf;

use super::{Config, ConfigError};
use crate::motion::MotionConfig;

#[test]
fn motion_section_parses_and_is_validated_with_its_line() {
    let e = Config::from_toml_str("[motion]\nalpha = 60.0\nkernels = 0\n", "m.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("m.toml:3") && e.contains("motion.kernels"),
        "{e}"
    );
    let e = Config::from_toml_str("[motion]\nkernel = 5\n", "m.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("kernel"), "{e}");
    let c = Config::from_toml_str("[motion]\nalpha = 40.0\n", "m.toml").unwrap();
    assert_eq!((c.motion.alpha, c.motion.kernels), (40.0, 1000));
    assert_eq!(
        Config::embedded_sim().unwrap().motion,
        MotionConfig::default()
    );
}

#[test]
fn capture_v4l2_errors_name_the_file_line_and_key() {
    let text = "[capture]\nfps = 30.0\n\n[[capture.v4l2]]\ndevice = \"/dev/video0\"\n\
                    exposure_auto = \"auto\"\nexposure_absolute = 100\n";
    match Config::from_toml_str(text, "lab.toml") {
        Err(ConfigError::Invalid { key, line, .. }) => {
            assert_eq!(key, "capture.v4l2[0].exposure_absolute");
            assert_eq!(line, 7);
        }
        other => panic!("expected an invalid-value error, got {other:?}"),
    }
    // The old short form still parses.
    let old = "[capture]\ndevices = [\"/dev/video0\"]\n";
    let c = Config::from_toml_str(old, "old.toml").expect("valid");
    assert_eq!(
        c.capture.v4l2_camera(0).map(|s| s.device),
        Some(PathBuf::from("/dev/video0"))
    );
}

#[test]
fn an_unknown_execution_provider_names_its_key_and_the_allowed_values() {
    let text = "[detector.yolo]\nthreads = 1\nexecution_provider = \"gpu\"\n";
    let e = Config::from_toml_str(text, "lab.toml").unwrap_err();
    let msg = e.to_string();
    for allowed in ["`cpu`", "`cuda`", "`tensorrt`", "`openvino`"] {
        assert!(msg.contains(allowed), "{msg}");
    }
    match e {
        ConfigError::Parse { key, line, .. } => {
            assert_eq!(key.as_deref(), Some("detector.yolo.execution_provider"));
            assert_eq!(line, 3);
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
    let c = Config::from_toml_str("[detector.yolo]\nexecution_provider = \"cuda\"\n", "l.toml")
        .expect("valid");
    assert_eq!(
        c.detector.yolo.execution_provider,
        crate::vision::config::ExecutionProvider::Cuda
    );
    assert_eq!(
        Config::embedded_sim()
            .unwrap()
            .detector
            .yolo
            .execution_provider,
        crate::vision::config::ExecutionProvider::Cpu
    );
}
