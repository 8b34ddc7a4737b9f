//! YOLOv5 / YOLOv8 ONNX exports through ONNX Runtime (`ort`, library loaded at run
//! time; see [`runtime`]).
//!
//! Per frame: letterbox into the `[1, 3, S, S]` input ([`letterbox`]), run the session,
//! decode the outputs by their shapes ([`decode`]: v8 `[1, 4+C, A]`, v5 `[1, A, 5+C]`,
//! raw v5 heads `[1, 3, S/s, S/s, 5+C]` or `[1, 3·(5+C), S/s, S/s]` per stride `s`,
//! [`raw_head`]), threshold, class filter, NMS, boxes mapped back to the frame. The
//! session runs on `detector.yolo.execution_provider` ([`runtime::execution_providers`]:
//! refused at start when the loaded library lacks it) and is warmed up at start with one
//! run on a grey input, which also fixes the output layout.
//!
//! COCO exports (80 classes) get COCO's names when `class_names` is empty; the papers'
//! objects are bottle (39), bowl (45) and orange (49) there (SPEC §3).

pub mod decode;
pub mod letterbox;
pub mod raw_head;
pub mod runtime;

use std::path::Path;
use std::time::{Duration, Instant};

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::TensorRef;

use super::{DetectError, Detection, Detector, DetectorStats, check_region};
use crate::vision::config::{MAX_RAW_LEVELS, YoloConfig};
use crate::vision::frame::{ImageFrame, PixelRegion};
use decode::{DecodeParams, Dropped, Layout};
use letterbox::Resampler;

/// The 80 COCO class names in the order of COCO-trained YOLO exports.
pub const COCO_CLASSES: [&str; 80] = [
    "person",
    "bicycle",
    "car",
    "motorcycle",
    "airplane",
    "bus",
    "train",
    "truck",
    "boat",
    "traffic light",
    "fire hydrant",
    "stop sign",
    "parking meter",
    "bench",
    "bird",
    "cat",
    "dog",
    "horse",
    "sheep",
    "cow",
    "elephant",
    "bear",
    "zebra",
    "giraffe",
    "backpack",
    "umbrella",
    "handbag",
    "tie",
    "suitcase",
    "frisbee",
    "skis",
    "snowboard",
    "sports ball",
    "kite",
    "baseball bat",
    "baseball glove",
    "skateboard",
    "surfboard",
    "tennis racket",
    "bottle",
    "wine glass",
    "cup",
    "fork",
    "knife",
    "spoon",
    "bowl",
    "banana",
    "apple",
    "sandwich",
    "orange",
    "broccoli",
    "carrot",
    "hot dog",
    "pizza",
    "donut",
    "cake",
    "chair",
    "couch",
    "potted plant",
    "bed",
    "dining table",
    "toilet",
    "tv",
    "laptop",
    "mouse",
    "remote",
    "keyboard",
    "cell phone",
    "microwave",
    "oven",
    "toaster",
    "sink",
    "refrigerator",
    "book",
    "clock",
    "vase",
    "scissors",
    "teddy bear",
    "hair drier",
    "toothbrush",
];

/// Time spent in each stage of the last frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Letterbox into the input tensor.
    pub pre: Duration,
    /// `Session::run`.
    pub inference: Duration,
    /// Decode, threshold, NMS, mapping back.
    pub post: Duration,
}

/// A YOLO detector running one ONNX model.
pub struct YoloDetector {
    session: Session,
    model: String,
    input_name: String,
    /// The decoded outputs, in the order of [`Layout::outputs`].
    output_names: Vec<String>,
    input_size: u32,
    layout: Layout,
    names: Vec<String>,
    keep: Vec<bool>,
    confidence: f32,
    nms_iou: f32,
    max_detections: usize,
    resampler: Resampler,
    input: Vec<f32>,
    stats: DetectorStats,
    times: StageTimes,
}

fn inference_error(model: &str) -> impl Fn(String) -> DetectError + '_ {
    move |why| DetectError::Inference {
        path: model.to_string(),
        why,
    }
}

impl YoloDetector {
    /// Loads ONNX Runtime and the model of `config`, warms the session up and decides the
    /// output layout. `classes` (names) limits the reported classes; empty = all.
    pub fn new(config: &YoloConfig, classes: &[String]) -> Result<Self, DetectError> {
        let model = config.model.display().to_string();
        let meta = std::fs::metadata(&config.model).map_err(|e| DetectError::ModelMissing {
            path: model.clone(),
            why: e.to_string(),
        })?;
        if !meta.is_file() {
            return Err(DetectError::ModelMissing {
                path: model,
                why: "not a file".into(),
            });
        }
        let env = runtime::environment(config.runtime_library.as_deref())?;
        let providers = runtime::execution_providers(config.execution_provider)?;
        let fail = inference_error(&model);
        let session = Session::builder(&env)
            .map_err(|e| fail(e.to_string()))?
            .with_execution_providers(providers)
            .map_err(|e| runtime::provider_failed(config.execution_provider, e.to_string()))?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| fail(e.to_string()))?
            .with_intra_threads(config.threads)
            .map_err(|e| fail(e.to_string()))?
            .commit_from_file(&config.model)
            .map_err(|e| fail(e.to_string()))?;
        Self::from_session(session, &model, config, classes)
    }

    fn from_session(
        mut session: Session,
        model: &str,
        config: &YoloConfig,
        classes: &[String],
    ) -> Result<Self, DetectError> {
        let shape_error = |why: String| DetectError::UnexpectedShape {
            path: model.to_string(),
            why,
        };
        let [input] = session.inputs() else {
            return Err(shape_error(format!(
                "has {} inputs; a YOLO export has one image input",
                session.inputs().len()
            )));
        };
        let input_name = input.name().to_string();
        let dims: Vec<i64> = input
            .dtype()
            .tensor_shape()
            .map(|s| s.iter().copied().collect())
            .unwrap_or_default();
        let input_size = match dims.as_slice() {
            [_, 3, h, w] if *h > 0 && *w > 0 => {
                if h != w {
                    return Err(shape_error(format!(
                        "input shape {dims:?} is not square; export with a square image size"
                    )));
                }
                u32::try_from(*h).map_err(|_| shape_error(format!("input shape {dims:?}")))?
            }
            [_, 3, _, _] => config.input_size,
            _ => {
                return Err(shape_error(format!(
                    "input shape {dims:?} is not [1, 3, S, S] (planar RGB)"
                )));
            }
        };
        let all_names: Vec<String> = session
            .outputs()
            .iter()
            .map(|o| o.name().to_string())
            .collect();
        if all_names.is_empty() {
            return Err(shape_error("has no outputs".into()));
        }

        // Warm-up: one run on a grey image; its output shapes fix the layout.
        let s = input_size as usize;
        let grey = vec![letterbox::PAD_VALUE; 3 * s * s];
        let fail = inference_error(model);
        let out_shapes: Vec<Vec<i64>> = {
            let tensor = TensorRef::from_array_view(([1usize, 3, s, s], &*grey))
                .map_err(|e| fail(e.to_string()))?;
            let outputs = session
                .run(ort::inputs![input_name.as_str() => tensor])
                .map_err(|e| fail(e.to_string()))?;
            let mut shapes = Vec::with_capacity(all_names.len());
            for (i, name) in all_names.iter().enumerate() {
                let value = outputs
                    .get(name)
                    .ok_or_else(|| shape_error(format!("output `{name}` missing")))?;
                match value.try_extract_tensor::<f32>() {
                    Ok((shape, _)) => shapes.push(shape.iter().copied().collect()),
                    // Only the first output must be a tensor of boxes; others that are
                    // not f32 (rank 0 here) are never taken as raw heads.
                    Err(_) if i > 0 => shapes.push(Vec::new()),
                    Err(e) => {
                        return Err(shape_error(format!(
                            "output `{name}` is not an f32 tensor: {e}"
                        )));
                    }
                }
            }
            shapes
        };
        let configured = (!config.class_names.is_empty()).then_some(config.class_names.len());
        let layout = decode::layout_of_outputs(
            &out_shapes,
            input_size,
            config.layout,
            configured,
            &config.anchors,
        )
        .map_err(shape_error)?;
        let output_names: Vec<String> = layout
            .outputs()
            .into_iter()
            .filter_map(|i| all_names.get(i).cloned())
            .collect();
        if output_names.is_empty() || output_names.len() > MAX_RAW_LEVELS {
            return Err(shape_error(format!(
                "layout {layout:?} decodes {} outputs; 1 to {MAX_RAW_LEVELS} are supported",
                output_names.len()
            )));
        }
        let names: Vec<String> = if !config.class_names.is_empty() {
            config.class_names.clone()
        } else if layout.classes() == COCO_CLASSES.len() {
            COCO_CLASSES.iter().map(|s| s.to_string()).collect()
        } else {
            return Err(DetectError::Config(format!(
                "model {model} has {} classes; list their names in detector.yolo.class_names",
                layout.classes()
            )));
        };
        if let Some(unknown) = classes.iter().find(|c| !names.contains(c)) {
            return Err(DetectError::Config(format!(
                "detector.classes names `{unknown}`, which model {model} does not know (it knows: {})",
                names.join(", ")
            )));
        }
        let keep = names
            .iter()
            .map(|n| classes.is_empty() || classes.contains(n))
            .collect();
        Ok(YoloDetector {
            session,
            model: model.to_string(),
            input_name,
            output_names,
            input_size,
            layout,
            names,
            keep,
            confidence: config.confidence_threshold,
            nms_iou: config.nms_iou_threshold,
            max_detections: config.max_detections,
            resampler: Resampler::default(),
            input: Vec::new(),
            stats: DetectorStats::default(),
            times: StageTimes::default(),
        })
    }

    /// The output layout found at warm-up.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Network input size (px).
    pub fn input_size(&self) -> u32 {
        self.input_size
    }

    /// Stage times of the last frame.
    pub fn stage_times(&self) -> StageTimes {
        self.times
    }

    /// The model file.
    pub fn model(&self) -> &Path {
        Path::new(&self.model)
    }
}

impl YoloDetector {
    /// Detection in `region` of `frame`, letterboxed in place; boxes in the full frame.
    fn detect_in(
        &mut self,
        frame: &ImageFrame,
        region: &PixelRegion,
    ) -> Result<Vec<Detection>, DetectError> {
        if let Err(e) = check_region(frame, region) {
            self.stats.bad_frames += 1;
            return Err(e);
        }
        self.stats.frames += 1;
        let t0 = Instant::now();
        let lb = self.resampler.run_region(
            &frame.data,
            frame.width,
            region,
            self.input_size,
            &mut self.input,
        );
        let t1 = Instant::now();
        let s = self.input_size as usize;
        let fail = inference_error(&self.model);
        let tensor = TensorRef::from_array_view(([1usize, 3, s, s], &*self.input))
            .map_err(|e| fail(e.to_string()))?;
        let outputs = self
            .session
            .run(ort::inputs![self.input_name.as_str() => tensor])
            .map_err(|e| fail(e.to_string()))?;
        let t2 = Instant::now();
        // The decoded outputs' data, borrowed from `outputs` (no copy, no allocation).
        let mut data: [&[f32]; MAX_RAW_LEVELS] = [&[]; MAX_RAW_LEVELS];
        for (i, (name, slot)) in self.output_names.iter().zip(&mut data).enumerate() {
            let value = outputs
                .get(name)
                .ok_or_else(|| DetectError::UnexpectedShape {
                    path: self.model.clone(),
                    why: format!("output `{name}` missing"),
                })?;
            let (shape, values) = value
                .try_extract_tensor::<f32>()
                .map_err(|e| fail(e.to_string()))?;
            if values.len() < self.layout.output_len(i) {
                return Err(DetectError::UnexpectedShape {
                    path: self.model.clone(),
                    why: format!(
                        "output `{name}` shape changed to {:?} after warm-up ({:?})",
                        shape.iter().collect::<Vec<_>>(),
                        self.layout
                    ),
                });
            }
            *slot = values;
        }
        let mut dropped = Dropped::default();
        let cands = decode::decode(
            data.get(..self.output_names.len()).unwrap_or(&data),
            &self.layout,
            &lb,
            &DecodeParams {
                confidence: self.confidence,
                keep: &self.keep,
                nms_iou: self.nms_iou,
                max_detections: self.max_detections,
            },
            &mut dropped,
        );
        self.stats.non_finite_boxes += dropped.non_finite;
        self.stats.degenerate_boxes += dropped.degenerate;
        let dets = cands
            .into_iter()
            .map(|c| Detection {
                class: self.names.get(c.class).cloned().unwrap_or_default(),
                class_id: c.class,
                score: c.score,
                bbox: c.bbox,
            })
            .collect();
        let t3 = Instant::now();
        self.times = StageTimes {
            pre: t1 - t0,
            inference: t2 - t1,
            post: t3 - t2,
        };
        Ok(dets)
    }
}

impl Detector for YoloDetector {
    fn detect(&mut self, frame: &ImageFrame) -> Result<Vec<Detection>, DetectError> {
        self.detect_in(frame, &PixelRegion::whole(frame.width, frame.height))
    }

    fn detect_region(
        &mut self,
        frame: &ImageFrame,
        region: &PixelRegion,
    ) -> Result<Vec<Detection>, DetectError> {
        self.detect_in(frame, region)
    }

    fn stats(&self) -> DetectorStats {
        self.stats
    }

    fn class_names(&self) -> &[String] {
        &self.names
    }
}
