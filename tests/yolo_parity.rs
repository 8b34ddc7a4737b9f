//! Parity of graspd's YOLO post-processing with ultralytics' (issue 16 point 1).
//!
//! `tests/data/yolo_parity/` holds an ONNX graph of the v8 output layout [1, 84, 8400]
//! (YOLOv8 / YOLO11 / YOLOv5u exports at 640, 80 classes) with a fixed raw output, three
//! images of different shapes, and `reference.json`: the boxes ultralytics' own ONNX predict
//! returned for them (tools/yolo_parity_reference.py, run once with ultralytics and torch,
//! neither of which the build or CI needs). graspd must return the same boxes: every
//! reference box has a graspd box of the same class within 1 px on every edge, and graspd
//! has no box beyond them.
//!
//! One documented difference: ultralytics clips after NMS and keeps what clipping squeezed
//! to zero area (boxes wholly inside the letterbox padding, e.g. `[0, 0, 37, 0]`); graspd
//! drops those (they locate nothing). They are left out of the reference side and counted.
//!
//! Needs ONNX Runtime (`pip install onnxruntime==1.31.1`, as scripts/test.sh does); without
//! it the test prints why it is skipped.

use std::path::PathBuf;

use graspd::vision::ImageFrame;
use graspd::vision::config::YoloConfig;
use graspd::vision::detect::Detector;
use graspd::vision::detect::yolo::YoloDetector;
use graspd::vision::detect::yolo::runtime::{self, RuntimeError};
use graspd::vision::image_io::read_image;
use serde::Deserialize;

#[derive(Deserialize)]
struct Reference {
    model: String,
    imgsz: u32,
    classes: usize,
    runs: Vec<Run>,
}

#[derive(Deserialize)]
struct Run {
    conf: f32,
    iou: f32,
    max_det: usize,
    images: std::collections::BTreeMap<String, Vec<RefBox>>,
}

#[derive(Deserialize)]
struct RefBox {
    class: usize,
    score: f32,
    xyxy: [f64; 4],
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/yolo_parity")
}

#[test]
fn graspd_keeps_the_boxes_ultralytics_keeps() {
    match runtime::environment(None) {
        Ok(_) => {}
        Err(e @ RuntimeError::NotFound { .. }) => {
            eprintln!("SKIPPED: {e}");
            return;
        }
        Err(e) => panic!("ONNX Runtime found but unusable: {e}"),
    }
    let text = std::fs::read_to_string(dir().join("reference.json")).expect("reference.json");
    let reference: Reference = serde_json::from_str(&text).expect("reference.json parses");
    assert_eq!(reference.runs.len(), 2);
    let mut compared = 0usize;
    let mut max_det_bound = false;
    for run in &reference.runs {
        let config = YoloConfig {
            model: dir().join(&reference.model),
            class_names: (0..reference.classes)
                .map(|c| format!("class{c}"))
                .collect(),
            input_size: reference.imgsz,
            confidence_threshold: run.conf,
            nms_iou_threshold: run.iou,
            max_detections: run.max_det,
            ..YoloConfig::default()
        };
        let mut detector = YoloDetector::new(&config, &[]).expect("the parity model loads");
        assert_eq!(run.images.len(), 3);
        for (name, want) in &run.images {
            let img = read_image(&dir().join(name)).expect("image");
            let mut frame = ImageFrame::new_rgb8("top", img.width, img.height);
            frame.data = img.data;
            let got = detector.detect(&frame).expect("detects");
            let what = format!(
                "conf {} iou {} max_det {}, {name}",
                run.conf, run.iou, run.max_det
            );
            max_det_bound |= want.len() == run.max_det;
            let (zero_area, want): (Vec<&RefBox>, Vec<&RefBox>) = want
                .iter()
                .partition(|b| b.xyxy[2] <= b.xyxy[0] || b.xyxy[3] <= b.xyxy[1]);
            assert!(
                want.len() > 100,
                "{what}: the reference should hold many boxes"
            );
            // One-to-one: each reference box claims the nearest unclaimed graspd box.
            let mut claimed = vec![false; got.len()];
            for w in &want {
                let hit = got.iter().enumerate().find(|(i, g)| {
                    let b = [g.bbox.xmin, g.bbox.ymin, g.bbox.xmax, g.bbox.ymax];
                    !claimed[*i]
                        && g.class_id == w.class
                        && b.iter().zip(&w.xyxy).all(|(a, r)| (a - r).abs() <= 1.0)
                        && (g.score - w.score).abs() <= 1e-3
                });
                let Some((i, _)) = hit else {
                    panic!(
                        "{what}: ultralytics' box class {} score {:.4} {:?} has no graspd box \
                         ({} graspd boxes)",
                        w.class,
                        w.score,
                        w.xyxy,
                        got.len()
                    );
                };
                claimed[i] = true;
            }
            let extra: Vec<_> = got
                .iter()
                .zip(&claimed)
                .filter(|(_, c)| !**c)
                .map(|(g, _)| (g.class_id, g.score, g.bbox))
                .collect();
            assert!(
                extra.is_empty(),
                "{what}: graspd boxes ultralytics does not have: {extra:?}"
            );
            eprintln!(
                "{what}: {} boxes agree ({} zero-area reference boxes left out)",
                want.len(),
                zero_area.len()
            );
            compared += want.len();
        }
    }
    assert!(
        max_det_bound,
        "one run must hit max_det, so the cut is compared"
    );
    assert!(compared > 600, "{compared}");
}
