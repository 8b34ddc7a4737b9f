//! The YOLO detector through ONNX Runtime: tiny constant-output models of both layouts
//! and of raw YOLOv5 heads in both memory layouts (tests/data, made by
//! tools/make_test_models.py), a model with a wrong output shape,
//! and the shipped sim detector on fresh renders (recall and precision at IoU 0.5).
//!
//! These need the ONNX Runtime library (`pip install onnxruntime==1.31.1`, or
//! ORT_DYLIB_PATH); without it each test prints why it is skipped.

use std::path::PathBuf;

use graspd::config::Config;
use graspd::sim::render::scene::{MatchCounts, match_detections, random_world, render_labelled};
use graspd::sim::render::{RenderOptions, SimRenderer};
use graspd::vision::config::{ExecutionProvider, YoloConfig, YoloLayout};
use graspd::vision::detect::yolo::YoloDetector;
use graspd::vision::detect::yolo::decode::Layout;
use graspd::vision::detect::yolo::raw_head::RawMemory;
use graspd::vision::detect::yolo::runtime::{self, ProviderError, RuntimeError};
use graspd::vision::detect::{DetectError, Detector};
use graspd::vision::{BoundingBox, CameraModel, ImageFrame, PixelRegion};

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// `None` (and a printed reason) when ONNX Runtime is not installed.
fn runtime_available() -> Option<()> {
    match runtime::environment(None) {
        Ok(_) => Some(()),
        Err(e @ RuntimeError::NotFound { .. }) => {
            eprintln!("SKIPPED: {e}");
            None
        }
        Err(e) => panic!("ONNX Runtime found but unusable: {e}"),
    }
}

fn config(model: &str) -> YoloConfig {
    YoloConfig {
        model: data(model),
        class_names: vec!["orange".into(), "bottle".into(), "bowl".into()],
        input_size: 64,
        confidence_threshold: 0.25,
        ..YoloConfig::default()
    }
}

#[test]
fn constant_v8_and_v5_models_give_the_same_boxes_through_ort() {
    if runtime_available().is_none() {
        return;
    }
    for model in ["yolo_v8_const.onnx", "yolo_v5_const.onnx"] {
        let mut d = YoloDetector::new(&config(model), &[]).expect("loads");
        let frame = ImageFrame::new_rgb8("top", 128, 96);
        let dets = d.detect(&frame).expect("runs");
        assert_eq!(dets.len(), 2, "{model}: {dets:?}");
        assert_eq!(dets[0].class, "orange");
        assert_eq!(
            dets[0].bbox,
            BoundingBox::new(32.0, 32.0, 48.0, 48.0),
            "{model}"
        );
        assert_eq!(dets[1].class, "bowl");
        assert_eq!(
            dets[1].bbox,
            BoundingBox::new(70.0, 38.0, 90.0, 50.0),
            "{model}"
        );
        let s = d.stats();
        assert_eq!((s.non_finite_boxes, s.degenerate_boxes), (1, 1), "{model}");
        // The class filter.
        let mut only_bowls = YoloDetector::new(&config(model), &["bowl".into()]).expect("loads");
        let dets = only_bowls.detect(&frame).expect("runs");
        assert_eq!(dets.len(), 1);
        assert_eq!(dets[0].class, "bowl");
        // A frame whose buffer does not match its header is refused and counted.
        let mut bad = ImageFrame::new_rgb8("top", 128, 96);
        bad.data.truncate(100);
        assert!(matches!(d.detect(&bad), Err(DetectError::BadFrame { .. })));
        assert_eq!(d.stats().bad_frames, 1);
    }
}

/// Boxes equal up to float rounding of the logits (IoU within 10⁻⁵ of 1).
fn near(a: &BoundingBox, b: &BoundingBox) -> bool {
    a.iou(b) > 1.0 - 1e-5
}

#[test]
fn raw_v5_head_models_decode_to_the_planted_boxes_through_ort() {
    if runtime_available().is_none() {
        return;
    }
    // Outputs in model order: stride 8, 16, 32 (permuted); stride 32, 8, 16 (channels).
    for (model, memory, outputs) in [
        ("yolo_v5_raw_permuted.onnx", RawMemory::Permuted, [0, 1, 2]),
        ("yolo_v5_raw_channels.onnx", RawMemory::Channels, [1, 2, 0]),
    ] {
        for layout in [YoloLayout::Auto, YoloLayout::V5Raw] {
            let c = YoloConfig {
                layout,
                ..config(model)
            };
            let mut d = YoloDetector::new(&c, &[]).expect("loads");
            let Layout::V5Raw(head) = d.layout() else {
                panic!("{model}: {:?}", d.layout());
            };
            let found: Vec<_> = head.levels.iter().map(|l| (l.stride, l.grid)).collect();
            assert_eq!(found, [(8, 8), (16, 4), (32, 2)], "{model}");
            assert!(head.levels.iter().all(|l| l.memory == memory), "{model}");
            assert_eq!(d.layout().outputs(), outputs, "{model}");
            let frame = ImageFrame::new_rgb8("top", 128, 96);
            let dets = d.detect(&frame).expect("runs");
            assert_eq!(dets.len(), 2, "{model}: {dets:?}");
            assert_eq!(dets[0].class, "orange");
            assert!((dets[0].score - 0.95 * 0.95).abs() < 1e-5, "{dets:?}");
            assert!(
                near(&dets[0].bbox, &BoundingBox::new(32.0, 32.0, 48.0, 48.0)),
                "{model}: {dets:?}"
            );
            assert_eq!(dets[1].class, "bowl");
            assert!((dets[1].score - 0.9 * 0.8).abs() < 1e-5, "{dets:?}");
            assert!(
                near(&dets[1].bbox, &BoundingBox::new(70.0, 38.0, 90.0, 50.0)),
                "{model}: {dets:?}"
            );
            let s = d.stats();
            assert_eq!((s.non_finite_boxes, s.degenerate_boxes), (1, 1), "{model}");
            let mut only_bowls = YoloDetector::new(&c, &["bowl".into()]).expect("loads");
            let dets = only_bowls.detect(&frame).expect("runs");
            assert_eq!(dets.len(), 1, "{model}: {dets:?}");
            assert_eq!(dets[0].class, "bowl");
        }
    }
    // Raw heads asked to be read as one v8 tensor: named error listing the shape.
    let c = YoloConfig {
        layout: YoloLayout::V8,
        ..config("yolo_v5_raw_permuted.onnx")
    };
    let e = YoloDetector::new(&c, &[]).err().expect("refused");
    assert!(matches!(e, DetectError::UnexpectedShape { .. }), "{e}");
    assert!(e.to_string().contains("[1, 3, 8, 8, 8]"), "{e}");
    // Anchors of only two levels for three heads.
    let mut c = config("yolo_v5_raw_channels.onnx");
    c.anchors.pop();
    let e = YoloDetector::new(&c, &[]).err().expect("refused");
    assert!(matches!(e, DetectError::UnexpectedShape { .. }), "{e}");
    assert!(e.to_string().contains("raw v5 heads"), "{e}");
}

#[test]
fn cpu_runs_and_a_provider_the_library_lacks_is_refused_naming_it() {
    if runtime_available().is_none() {
        return;
    }
    let frame = ImageFrame::new_rgb8("top", 128, 96);
    let cpu = YoloConfig {
        execution_provider: ExecutionProvider::Cpu,
        ..config("yolo_v8_const.onnx")
    };
    let mut d = YoloDetector::new(&cpu, &[]).expect("cpu loads");
    assert_eq!(d.detect(&frame).expect("runs").len(), 2);
    assert!(runtime::provider_available(ExecutionProvider::Cpu));
    let library = runtime::loaded_library()
        .expect("loaded")
        .display()
        .to_string();
    for (provider, ep, install) in [
        (
            ExecutionProvider::Cuda,
            "CUDAExecutionProvider",
            "onnxruntime-gpu",
        ),
        (
            ExecutionProvider::Tensorrt,
            "TensorrtExecutionProvider",
            "onnxruntime-gpu",
        ),
        (
            ExecutionProvider::Openvino,
            "OpenVINOExecutionProvider",
            "onnxruntime-openvino",
        ),
    ] {
        let c = YoloConfig {
            execution_provider: provider,
            ..cpu.clone()
        };
        let result = YoloDetector::new(&c, &[]);
        let key = format!(
            "detector.yolo.execution_provider = \"{}\"",
            provider.as_str()
        );
        if !runtime::provider_available(provider) {
            // The PyPI `onnxruntime` wheel (CPU only): refused, never run on the CPU.
            let e = result.err().expect("a missing provider is refused");
            assert!(
                matches!(
                    e,
                    DetectError::ExecutionProvider(ProviderError::Missing { .. })
                ),
                "{e}"
            );
            let msg = e.to_string();
            for part in [key.as_str(), ep, library.as_str(), install] {
                assert!(msg.contains(part), "`{part}` not in: {msg}");
            }
            eprintln!("{}: {msg}", provider.as_str());
        } else {
            // A library built with it: either it runs or its start-up failure is named.
            match result {
                Ok(mut d) => {
                    assert_eq!(d.detect(&frame).expect("runs").len(), 2);
                    eprintln!("{}: available in {library}, runs", provider.as_str());
                }
                Err(e) => {
                    assert!(
                        matches!(
                            e,
                            DetectError::ExecutionProvider(ProviderError::Failed { .. })
                        ),
                        "{e}"
                    );
                    assert!(e.to_string().contains(&key), "{e}");
                    eprintln!("{}: {e}", provider.as_str());
                }
            }
        }
    }
}

#[test]
fn unexpected_output_shape_is_a_named_error() {
    if runtime_available().is_none() {
        return;
    }
    let e = YoloDetector::new(&config("yolo_bad_shape.onnx"), &[])
        .err()
        .expect("refused");
    assert!(matches!(e, DetectError::UnexpectedShape { .. }), "{e}");
    assert!(e.to_string().contains("yolo_bad_shape.onnx"), "{e}");
    // One rank-4 output: not a set of raw heads; the message lists what was seen and expected.
    assert!(e.to_string().contains("[[1, 3, 8, 8]]"), "{e}");
    assert!(e.to_string().contains("raw v5 heads"), "{e}");
    // Right layout, wrong number of class names.
    let mut c = config("yolo_v8_const.onnx");
    c.class_names.push("cup".into());
    let e = YoloDetector::new(&c, &[]).err().expect("refused");
    assert!(matches!(e, DetectError::UnexpectedShape { .. }), "{e}");
    // A class filter naming a class the model does not have.
    let e = YoloDetector::new(&config("yolo_v8_const.onnx"), &["cup".into()])
        .err()
        .expect("refused");
    assert!(matches!(e, DetectError::Config(_)), "{e}");
}

#[test]
fn a_missing_or_corrupt_model_is_a_named_error() {
    let mut c = config("does_not_exist.onnx");
    let e = YoloDetector::new(&c, &[]).err().expect("refused");
    assert!(matches!(e, DetectError::ModelMissing { .. }), "{e}");
    assert!(e.to_string().contains("does_not_exist.onnx"));
    if runtime_available().is_none() {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, b"not a model").expect("write");
    c.model = junk;
    let e = YoloDetector::new(&c, &[]).err().expect("refused");
    assert!(matches!(e, DetectError::Inference { .. }), "{e}");
}

#[test]
fn shipped_sim_detector_finds_the_objects_in_fresh_renders() {
    if runtime_available().is_none() {
        return;
    }
    let config = Config::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("config/sim.toml"))
        .expect("sim config");
    let mut yolo = config.detector.yolo.clone();
    yolo.model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(&yolo.model);
    let mut detector =
        YoloDetector::new(&yolo, &config.detector.classes).expect("shipped model loads");
    let mut renderers: Vec<SimRenderer> = config
        .cameras
        .iter()
        .map(|c| SimRenderer::new(&CameraModel::from_config(c).expect("camera")))
        .collect();
    let mut counts = MatchCounts::default();
    // Seeds far from the training (1) and validation (2) sets' scene seeds.
    for k in 0..30u64 {
        let seed = 7_000_000 + k;
        let world = random_world(seed);
        for r in &mut renderers {
            let (frame, labels) = render_labelled(
                r,
                &world,
                k,
                &RenderOptions {
                    noise_std: 2.0,
                    seed,
                },
            );
            let dets = detector.detect(&frame).expect("detects");
            let dets: Vec<_> = dets
                .into_iter()
                .map(|d| (d.class, d.bbox, d.score))
                .collect();
            counts.add(match_detections(&labels, &dets, 0.5));
        }
    }
    let (r, p) = (counts.recall(), counts.precision());
    eprintln!("sim detector on 60 fresh frames: recall {r:.3}, precision {p:.3} ({counts:?})");
    assert!(counts.true_positives > 100, "{counts:?}");
    assert!(r >= 0.95, "recall {r:.3} < 0.95: {counts:?}");
    assert!(p >= 0.95, "precision {p:.3} < 0.95: {counts:?}");
}

/// A region of interest around a labelled object: the shipped detector on the region read
/// in place gives exactly the boxes it gives on a copy of the region, moved by the
/// region's origin, and still finds the object; the HSV fallback's default
/// `detect_region` (a copy) does the same; a region past the frame is refused.
#[test]
fn detection_in_a_region_maps_boxes_back_to_the_full_frame_exactly() {
    if runtime_available().is_none() {
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let config = Config::load(&root.join("config/sim.toml")).expect("sim config");
    let mut yolo = config.detector.yolo.clone();
    yolo.model = root.join(&yolo.model);
    let mut detector =
        YoloDetector::new(&yolo, &config.detector.classes).expect("shipped model loads");
    let mut renderer =
        SimRenderer::new(&CameraModel::from_config(&config.cameras[0]).expect("camera"));
    let mut found = 0;
    for k in 0..10u64 {
        let seed = 7_100_000 + k;
        let (frame, labels) = render_labelled(
            &mut renderer,
            &random_world(seed),
            k,
            &RenderOptions {
                noise_std: 2.0,
                seed,
            },
        );
        let Some(label) = labels.iter().find(|l| !l.ignore) else {
            continue;
        };
        // A 480×360 window around the object, inside the image: letterboxed into the
        // model's 320 at 2/3 instead of the full frame's 1/2 (the model was trained on full
        // frames; a much smaller region would show it objects larger than it learned).
        let b = label.bbox;
        let (cx, cy) = ((b.xmin + b.xmax) / 2.0, (b.ymin + b.ymax) / 2.0);
        let x0 = (cx - 240.0)
            .clamp(0.0, f64::from(frame.width) - 480.0)
            .round();
        let y0 = (cy - 180.0)
            .clamp(0.0, f64::from(frame.height) - 360.0)
            .round();
        let region = PixelRegion::covering(
            x0,
            y0,
            x0 + 480.0,
            y0 + 360.0,
            0.0,
            frame.width,
            frame.height,
        )
        .expect("inside the image");
        assert_eq!((region.width, region.height), (480, 360));
        let in_place = detector.detect_region(&frame, &region).expect("detects");
        let crop = frame.crop(&region).expect("fits");
        let (ox, oy) = (f64::from(region.x), f64::from(region.y));
        let on_copy: Vec<_> = detector
            .detect(&crop)
            .expect("detects")
            .into_iter()
            .map(|mut d| {
                let c = d.bbox;
                d.bbox = BoundingBox::new(c.xmin + ox, c.ymin + oy, c.xmax + ox, c.ymax + oy);
                d
            })
            .collect();
        assert_eq!(in_place, on_copy, "seed {seed}, region {region:?}");
        for d in &in_place {
            assert!(
                d.bbox.xmin >= ox && d.bbox.xmax <= ox + f64::from(region.width),
                "{d:?}"
            );
            assert!(
                d.bbox.ymin >= oy && d.bbox.ymax <= oy + f64::from(region.height),
                "{d:?}"
            );
        }
        if in_place
            .iter()
            .any(|d| d.class == label.class.name() && d.bbox.iou(&label.bbox) >= 0.5)
        {
            found += 1;
        }
    }
    assert!(
        found >= 5,
        "the object was found in {found} of the regions around it"
    );
    let frame = ImageFrame::new_rgb8("top", 64, 48);
    let past = PixelRegion {
        x: 40,
        y: 0,
        width: 30,
        height: 10,
    };
    let err = detector.detect_region(&frame, &past).unwrap_err();
    assert!(matches!(err, DetectError::BadFrame { .. }), "{err}");
    assert!(err.to_string().contains("does not lie inside"), "{err}");
    // The default implementation (a copy), through the HSV detector.
    let mut hsv = graspd::vision::detect::hsv::HsvDetector::new(
        &config.detector.hsv,
        &config.detector.classes,
    )
    .expect("hsv");
    let (frame, _) = render_labelled(
        &mut renderer,
        &random_world(7_100_000),
        0,
        &RenderOptions {
            noise_std: 0.0,
            seed: 1,
        },
    );
    let region = PixelRegion {
        x: 100,
        y: 60,
        width: 300,
        height: 250,
    };
    let in_region = hsv.detect_region(&frame, &region).expect("hsv region");
    let crop = frame.crop(&region).expect("fits");
    let on_copy = hsv.detect(&crop).expect("hsv copy");
    assert_eq!(in_region.len(), on_copy.len());
    for (a, b) in in_region.iter().zip(&on_copy) {
        assert_eq!(
            a.bbox,
            BoundingBox::new(
                b.bbox.xmin + 100.0,
                b.bbox.ymin + 60.0,
                b.bbox.xmax + 100.0,
                b.bbox.ymax + 60.0
            )
        );
    }
    assert!(
        hsv.detect_region(
            &frame,
            &PixelRegion {
                x: 0,
                y: 0,
                width: 0,
                height: 5
            }
        )
        .is_err()
    );
}
