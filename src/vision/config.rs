//! Configuration sections of the vision stage: `[[cameras]]`, `[capture]`,
//! `[localization]` and `[detector]`, with their validation.
//!
//! Units: metres, pixels, degrees where the key says `_deg`. Every struct has
//! `deny_unknown_fields`; defaults are paper A's rig (640×480 webcams, 78° view).

use std::path::PathBuf;
use std::time::Duration;

use crate::problem::ConfigProblem;
use serde::{Deserialize, Serialize};

use crate::bounds::Bounds;

/// One `[[cameras]]` entry: intrinsics, distortion and pose of a camera.
///
/// Camera frame: x right, y down, z forward (optical axis). Pixel coordinates are
/// continuous, the image spans `[0, width] × [0, height]` and pixel `i` covers
/// `[i, i+1)`; an OpenCV calibration (pixel centres at integers) gives `cx`, `cy`
/// 0.5 px smaller than this convention.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Unique name, used in frames, detections and logs.
    pub name: String,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length in x (px).
    pub fx: f64,
    /// Focal length in y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// OpenCV radial-tangential distortion `[k1, k2, p1, p2, k3]`.
    #[serde(default)]
    pub distortion: [f64; 5],
    /// Camera origin in the robot base frame (m).
    pub position: [f64; 3],
    /// Rotation from the camera frame to the base frame, unit quaternion `[qx, qy, qz, qw]`.
    pub orientation: [f64; 4],
    /// Diagonal view angle (deg), used by the paper's localization method (paper A: 78°).
    #[serde(default = "default_fov")]
    pub fov_diagonal_deg: f64,
}

fn default_fov() -> f64 {
    78.0
}

/// Which camera backend produces frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CaptureBackend {
    /// The built-in renderer of the simulated world.
    #[default]
    Sim,
    /// A folder of images per camera, replayed.
    Files,
    /// V4L2 devices (feature `hardware`).
    V4l2,
}

/// `[capture]`: where frames come from, per camera in `[[cameras]]` order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CaptureConfig {
    /// `sim`, `files` or `v4l2`.
    pub backend: CaptureBackend,
    /// Frame rate (frames/s). Paper B: 30.
    pub fps: f64,
    /// `files`: one folder of images per camera (PNG or PPM, replayed in name order).
    pub folders: Vec<PathBuf>,
    /// `files`: start again at the first image after the last one.
    pub loop_files: bool,
    /// `v4l2`: one device per camera, e.g. `/dev/video0` (the short form: no controls;
    /// `[[capture.v4l2]]` entries replace it).
    pub devices: Vec<PathBuf>,
    /// `v4l2`: one `[[capture.v4l2]]` entry per camera, in `[[cameras]]` order: device,
    /// pixel format and UVC controls ([`super::v4l2::settings`]).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub v4l2: Vec<super::v4l2::V4l2CameraConfig>,
    /// Longest wait between reconnection attempts of a vanished camera (s).
    pub reconnect_max_backoff_s: f64,
    /// `sim`: standard deviation of the per-pixel noise (0–255 scale).
    pub sim_noise: f64,
}

impl CaptureConfig {
    /// `capture.fps`: one frame in ten seconds to 1000 frames/s (the period `1/fps` stays
    /// a representable duration).
    pub const FPS: Bounds = Bounds::new(0.1, 1000.0, "frames/s");
    /// `capture.reconnect_max_backoff_s`: 1 ms to an hour.
    pub const RECONNECT_MAX_BACKOFF_S: Bounds = Bounds::new(0.001, 3600.0, "s");

    /// The frame period `1/fps` (33 ms when out of bounds; validation refuses that).
    pub fn frame_period(fps: f64) -> Duration {
        Self::FPS.period(fps).unwrap_or(Duration::from_millis(33))
    }

    /// The longest wait between reconnection attempts (the default's when out of bounds).
    pub fn max_backoff(&self) -> Duration {
        Self::RECONNECT_MAX_BACKOFF_S
            .seconds(self.reconnect_max_backoff_s)
            .unwrap_or(Duration::from_secs(2))
    }

    /// The V4L2 settings of camera `i`: its `[[capture.v4l2]]` entry, or its
    /// `capture.devices` path with the defaults.
    pub fn v4l2_camera(&self, i: usize) -> Option<super::v4l2::V4l2CameraConfig> {
        self.v4l2.get(i).cloned().or_else(|| {
            self.devices
                .get(i)
                .map(|d| super::v4l2::V4l2CameraConfig::for_device(d.clone()))
        })
    }
}

impl Default for CaptureConfig {
    fn default() -> Self {
        CaptureConfig {
            backend: CaptureBackend::Sim,
            fps: 30.0,
            folders: Vec::new(),
            loop_files: false,
            devices: Vec::new(),
            v4l2: Vec::new(),
            reconnect_max_backoff_s: 2.0,
            sim_noise: 2.0,
        }
    }
}

/// Localization method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LocalizationMethod {
    /// Paper A's perpendicular top/side cameras, eqs. (1)–(13).
    #[default]
    Paper,
    /// Two-view triangulation with calibrated pinhole cameras.
    Calibrated,
}

impl LocalizationMethod {
    /// The name used in config files, CLI flags and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            LocalizationMethod::Paper => "paper",
            LocalizationMethod::Calibrated => "calibrated",
        }
    }
}

/// Per-pixel angle model of the paper's method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PixelAngle {
    /// Paper A: `k = tan(θ/N)`.
    #[default]
    Paper,
    /// Pinhole at the image centre: `k = 2·tan(θ/2)/N` (19% larger for 78°).
    Pinhole,
}

/// `[localization]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalizationConfig {
    /// `paper` or `calibrated`.
    pub method: LocalizationMethod,
    /// A box with an edge this close to its image's border (px) is refused: the object is
    /// cut by the border, the box covers only its visible part and its centre is not the
    /// object's. The shipped detector puts 93 % of such cut edges within 1 px of the
    /// border and 95 % within 2 px (`graspd sim-fit-boxes --border-scenes 1500`).
    pub border_margin_px: f64,
    /// Parameters of the paper's method.
    pub paper: PaperLocalizationConfig,
    /// Parameters of the calibrated triangulation.
    pub calibrated: CalibratedLocalizationConfig,
}

impl Default for LocalizationConfig {
    fn default() -> Self {
        LocalizationConfig {
            method: LocalizationMethod::default(),
            border_margin_px: 2.0,
            paper: PaperLocalizationConfig::default(),
            calibrated: CalibratedLocalizationConfig::default(),
        }
    }
}

/// `[localization.paper]`: paper A §3.1, eqs. (5)–(8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PaperLocalizationConfig {
    /// H: distance (m) along the top camera's optical axis from the top camera to the
    /// side camera's optical axis (eq. 5: `d1 = H + C_Z^S`).
    pub h_m: f64,
    /// D: distance (m) along the side camera's optical axis from the side camera to the
    /// top camera's optical axis (eq. 6: `d2 = D + C_Y^T`).
    pub d_m: f64,
    /// `paper` (`k = tan(θ/N)`) or `pinhole` (`k = 2·tan(θ/2)/N`).
    pub pixel_angle: PixelAngle,
    /// Largest allowed difference (m) between X seen by the top camera (eq. 1) and by
    /// the side camera (eq. 3).
    pub x_tolerance_m: f64,
}

impl Default for PaperLocalizationConfig {
    fn default() -> Self {
        PaperLocalizationConfig {
            h_m: 0.865,
            d_m: 0.75,
            pixel_angle: PixelAngle::Paper,
            x_tolerance_m: 0.05,
        }
    }
}

/// `[localization.calibrated]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibratedLocalizationConfig {
    /// Standard deviation of a box-centre measurement (px), for the uncertainty estimate.
    pub pixel_std_px: f64,
    /// Iterations of the Levenberg–Marquardt refinement.
    pub max_iterations: u32,
    /// Largest accepted RMS reprojection error (px); above it the two boxes do not
    /// see the same point.
    pub max_reprojection_error_px: f64,
}

impl Default for CalibratedLocalizationConfig {
    fn default() -> Self {
        CalibratedLocalizationConfig {
            pixel_std_px: 1.0,
            max_iterations: 20,
            max_reprojection_error_px: 20.0,
        }
    }
}

/// Detector backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DetectorBackend {
    /// A YOLOv5/YOLOv8 ONNX export through ONNX Runtime.
    #[default]
    Yolo,
    /// Per-class HSV thresholds, largest blob per class.
    Hsv,
}

/// Output layout of a YOLO ONNX export.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum YoloLayout {
    /// Decide from the output shape.
    #[default]
    Auto,
    /// `[1, anchors, 5 + classes]` (box, objectness, class scores).
    V5,
    /// `[1, 4 + classes, anchors]` (box, class scores).
    V8,
    /// Raw YOLOv5 Detect-layer heads, one per stride (8, 16, 32):
    /// `[1, anchors, H, W, 5 + classes]` or `[1, anchors·(5 + classes), H, W]` logits,
    /// decoded with `detector.yolo.anchors`.
    #[serde(rename = "v5-raw")]
    V5Raw,
}

/// The ONNX Runtime execution provider of the YOLO session
/// (`detector.yolo.execution_provider`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ExecutionProvider {
    /// ONNX Runtime's own CPU kernels (every ONNX Runtime build has them).
    #[default]
    Cpu,
    /// NVIDIA CUDA (the `onnxruntime-gpu` build).
    Cuda,
    /// NVIDIA TensorRT, with CUDA for the nodes TensorRT does not take (`onnxruntime-gpu`).
    Tensorrt,
    /// Intel OpenVINO (the `onnxruntime-openvino` build).
    Openvino,
}

impl ExecutionProvider {
    /// Every provider, in the order the config documents them.
    pub const ALL: [ExecutionProvider; 4] = [
        ExecutionProvider::Cpu,
        ExecutionProvider::Cuda,
        ExecutionProvider::Tensorrt,
        ExecutionProvider::Openvino,
    ];

    /// The name used in config files.
    pub fn as_str(self) -> &'static str {
        match self {
            ExecutionProvider::Cpu => "cpu",
            ExecutionProvider::Cuda => "cuda",
            ExecutionProvider::Tensorrt => "tensorrt",
            ExecutionProvider::Openvino => "openvino",
        }
    }
}

/// YOLOv5's default anchors (P3/8, P4/16, P5/32; `w, h` pairs in input pixels), from
/// the Ultralytics YOLOv5 model configs (`models/yolov5s.yaml`, `anchors:`).
pub const YOLOV5_ANCHORS: [[f32; 6]; 3] = [
    [10.0, 13.0, 16.0, 30.0, 33.0, 23.0],
    [30.0, 61.0, 62.0, 45.0, 59.0, 119.0],
    [116.0, 90.0, 156.0, 198.0, 373.0, 326.0],
];

/// Most raw-head levels (strides 8, 16, 32, 64: YOLOv5's P6 models have four).
pub const MAX_RAW_LEVELS: usize = 4;

/// Most anchors per raw-head level.
pub const MAX_ANCHORS_PER_LEVEL: usize = 16;

/// `[detector]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// `yolo` or `hsv`.
    pub backend: DetectorBackend,
    /// Class names this system cares about; other classes are dropped.
    pub classes: Vec<String>,
    /// The YOLO backend.
    pub yolo: YoloConfig,
    /// The HSV backend: one entry per class.
    pub hsv: Vec<HsvClassConfig>,
}

/// `[detector.yolo]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct YoloConfig {
    /// The ONNX model file (relative paths: to the working directory).
    pub model: PathBuf,
    /// Names of the model's classes in output order; empty = COCO's 80 when the model has 80.
    pub class_names: Vec<String>,
    /// Square network input size (px).
    pub input_size: u32,
    /// `auto`, `v5`, `v8` or `v5-raw`.
    pub layout: YoloLayout,
    /// Anchors of raw YOLOv5 heads: one list per level (stride 8, 16, 32[, 64]), each
    /// `[w0, h0, w1, h1, …]` in input pixels. Only used when the outputs are raw heads.
    pub anchors: Vec<Vec<f32>>,
    /// Minimum score (v5: objectness × class probability) of a kept box.
    pub confidence_threshold: f32,
    /// IoU above which NMS suppresses the lower-scored box of the same class.
    pub nms_iou_threshold: f32,
    /// At most this many boxes per frame after NMS.
    pub max_detections: usize,
    /// The ONNX Runtime shared library; absent = `ORT_DYLIB_PATH`, then a Python `onnxruntime`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub runtime_library: Option<PathBuf>,
    /// Intra-op threads of ONNX Runtime.
    pub threads: usize,
    /// `cpu`, `cuda`, `tensorrt` or `openvino`; one the loaded library lacks is refused
    /// at start (never a silent fall-back to the CPU).
    pub execution_provider: ExecutionProvider,
}

impl Default for YoloConfig {
    fn default() -> Self {
        YoloConfig {
            model: PathBuf::from("models/sim_detector.onnx"),
            class_names: Vec::new(),
            input_size: 320,
            layout: YoloLayout::Auto,
            anchors: YOLOV5_ANCHORS.iter().map(|l| l.to_vec()).collect(),
            confidence_threshold: 0.4,
            nms_iou_threshold: 0.45,
            max_detections: 50,
            runtime_library: None,
            threads: 1,
            execution_provider: ExecutionProvider::Cpu,
        }
    }
}

/// One `[[detector.hsv]]` entry: HSV box of one class.
///
/// Hue in degrees `[0, 360)`; `hue_min > hue_max` wraps through 0 (reds).
/// Saturation and value in `[0, 1]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HsvClassConfig {
    /// Class name reported for blobs of this colour.
    pub class: String,
    /// Lowest hue (deg).
    pub hue_min: f32,
    /// Highest hue (deg).
    pub hue_max: f32,
    /// Lowest saturation.
    pub saturation_min: f32,
    /// Highest saturation.
    #[serde(default = "one")]
    pub saturation_max: f32,
    /// Lowest value (brightness).
    pub value_min: f32,
    /// Highest value.
    #[serde(default = "one")]
    pub value_max: f32,
    /// Smallest blob (px) reported.
    #[serde(default = "default_min_area")]
    pub min_area_px: u32,
}

fn one() -> f32 {
    1.0
}

fn default_min_area() -> u32 {
    30
}

fn bad(key: String, message: String) -> Result<(), ConfigProblem> {
    Err(ConfigProblem { key, message })
}

fn finite_positive(key: String, v: f64) -> Result<(), ConfigProblem> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bad(key, format!("is {v}; must be a finite number > 0"))
    }
}

fn within(key: String, v: f64, lo: f64, hi: f64) -> Result<(), ConfigProblem> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        bad(key, format!("is {v}; allowed: {lo} to {hi}"))
    }
}

fn bounded(key: &str, v: f64, bounds: &Bounds) -> Result<(), ConfigProblem> {
    match bounds.config_message(v) {
        Some(message) => bad(key.into(), message),
        None => Ok(()),
    }
}

/// Checks one camera entry; `i` is its index in `[[cameras]]`.
pub fn validate_camera(i: usize, c: &CameraConfig) -> Result<(), ConfigProblem> {
    let key = |k: &str| format!("cameras[{i}].{k}");
    if c.name.trim().is_empty() {
        bad(key("name"), "is empty; give every camera a name".into())?;
    }
    for (k, v) in [("width", c.width), ("height", c.height)] {
        if !(1..=16384).contains(&v) {
            bad(key(k), format!("is {v}; allowed: 1 to 16384 px"))?;
        }
    }
    finite_positive(key("fx"), c.fx)?;
    finite_positive(key("fy"), c.fy)?;
    within(key("cx"), c.cx, 0.0, f64::from(c.width))?;
    within(key("cy"), c.cy, 0.0, f64::from(c.height))?;
    for (j, &d) in c.distortion.iter().enumerate() {
        within(format!("cameras[{i}].distortion[{j}]"), d, -10.0, 10.0)?;
    }
    for (j, &p) in c.position.iter().enumerate() {
        within(format!("cameras[{i}].position[{j}]"), p, -100.0, 100.0)?;
    }
    let norm = c.orientation.iter().map(|q| q * q).sum::<f64>().sqrt();
    if !(norm.is_finite() && (norm - 1.0).abs() <= 1e-3) {
        bad(
            key("orientation"),
            format!("has norm {norm}; must be a unit quaternion [qx, qy, qz, qw] (norm 1 ± 0.001)"),
        )?;
    }
    if !(c.fov_diagonal_deg.is_finite() && c.fov_diagonal_deg > 0.0 && c.fov_diagonal_deg < 180.0) {
        bad(
            key("fov_diagonal_deg"),
            format!("is {}; must be in (0, 180) degrees", c.fov_diagonal_deg),
        )?;
    }
    Ok(())
}

/// Checks `[[cameras]]`, `[capture]`, `[localization]` and `[detector]`.
pub fn validate(
    cameras: &[CameraConfig],
    capture: &CaptureConfig,
    localization: &LocalizationConfig,
    detector: &DetectorConfig,
) -> Result<(), ConfigProblem> {
    for (i, c) in cameras.iter().enumerate() {
        validate_camera(i, c)?;
        if let Some(j) = cameras[..i].iter().position(|o| o.name == c.name) {
            bad(
                format!("cameras[{i}].name"),
                format!("`{}` is already the name of cameras[{j}]", c.name),
            )?;
        }
    }

    bounded("capture.fps", capture.fps, &CaptureConfig::FPS)?;
    bounded(
        "capture.reconnect_max_backoff_s",
        capture.reconnect_max_backoff_s,
        &CaptureConfig::RECONNECT_MAX_BACKOFF_S,
    )?;
    within("capture.sim_noise".into(), capture.sim_noise, 0.0, 100.0)?;
    let per_camera = match capture.backend {
        CaptureBackend::Files => Some(("capture.folders", capture.folders.len())),
        CaptureBackend::V4l2 | CaptureBackend::Sim => None,
    };
    super::v4l2::settings::validate(
        &capture.v4l2,
        &capture.devices,
        cameras.len(),
        capture.backend == CaptureBackend::V4l2,
    )?;
    if let Some((k, n)) = per_camera
        && n != cameras.len()
    {
        bad(
            k.into(),
            format!(
                "has {n} entries; give one per [[cameras]] entry ({})",
                cameras.len()
            ),
        )?;
    }

    // An eighth of the smallest image side: a larger margin would refuse most boxes.
    let smallest_side = cameras
        .iter()
        .map(|c| c.width.min(c.height))
        .min()
        .map_or(f64::MAX, f64::from);
    within(
        "localization.border_margin_px".into(),
        localization.border_margin_px,
        0.0,
        (smallest_side / 8.0).min(100.0),
    )?;
    let p = &localization.paper;
    finite_positive("localization.paper.h_m".into(), p.h_m)?;
    finite_positive("localization.paper.d_m".into(), p.d_m)?;
    finite_positive("localization.paper.x_tolerance_m".into(), p.x_tolerance_m)?;
    let c = &localization.calibrated;
    finite_positive(
        "localization.calibrated.pixel_std_px".into(),
        c.pixel_std_px,
    )?;
    if !(1..=1000).contains(&c.max_iterations) {
        bad(
            "localization.calibrated.max_iterations".into(),
            format!("is {}; allowed: 1 to 1000", c.max_iterations),
        )?;
    }
    finite_positive(
        "localization.calibrated.max_reprojection_error_px".into(),
        c.max_reprojection_error_px,
    )?;

    let y = &detector.yolo;
    if !(32..=4096).contains(&y.input_size) || !y.input_size.is_multiple_of(32) {
        bad(
            "detector.yolo.input_size".into(),
            format!(
                "is {}; must be a multiple of 32 from 32 to 4096",
                y.input_size
            ),
        )?;
    }
    within(
        "detector.yolo.confidence_threshold".into(),
        f64::from(y.confidence_threshold),
        0.0,
        1.0,
    )?;
    within(
        "detector.yolo.nms_iou_threshold".into(),
        f64::from(y.nms_iou_threshold),
        0.0,
        1.0,
    )?;
    if !(1..=10_000).contains(&y.max_detections) {
        bad(
            "detector.yolo.max_detections".into(),
            format!("is {}; allowed: 1 to 10000", y.max_detections),
        )?;
    }
    validate_anchors(&y.anchors)?;
    if !(1..=256).contains(&y.threads) {
        bad(
            "detector.yolo.threads".into(),
            format!("is {}; allowed: 1 to 256", y.threads),
        )?;
    }
    for (i, h) in detector.hsv.iter().enumerate() {
        let key = |k: &str| format!("detector.hsv[{i}].{k}");
        if h.class.trim().is_empty() {
            bad(key("class"), "is empty; name the class".into())?;
        }
        within(key("hue_min"), f64::from(h.hue_min), 0.0, 360.0)?;
        within(key("hue_max"), f64::from(h.hue_max), 0.0, 360.0)?;
        for (k, lo, hi) in [
            ("saturation", h.saturation_min, h.saturation_max),
            ("value", h.value_min, h.value_max),
        ] {
            within(key(&format!("{k}_min")), f64::from(lo), 0.0, 1.0)?;
            within(key(&format!("{k}_max")), f64::from(hi), 0.0, 1.0)?;
            if lo > hi {
                bad(
                    key(&format!("{k}_max")),
                    format!("is {hi}; must be at least {k}_min = {lo}"),
                )?;
            }
        }
    }
    if detector.backend == DetectorBackend::Hsv && detector.hsv.is_empty() {
        bad(
            "detector.hsv".into(),
            "is empty but detector.backend = \"hsv\"; add one [[detector.hsv]] per class".into(),
        )?;
    }
    Ok(())
}

/// Checks `detector.yolo.anchors`: 1 to [`MAX_RAW_LEVELS`] levels with the same number
/// (1 to [`MAX_ANCHORS_PER_LEVEL`]) of `w, h` pairs each, every size finite and > 0.
fn validate_anchors(levels: &[Vec<f32>]) -> Result<(), ConfigProblem> {
    let key = "detector.yolo.anchors";
    if !(1..=MAX_RAW_LEVELS).contains(&levels.len()) {
        bad(
            key.into(),
            format!(
                "has {} levels; give 1 to {MAX_RAW_LEVELS} lists (strides 8, 16, 32, 64), \
                 e.g. YOLOv5's [[10, 13, 16, 30, 33, 23], [30, 61, 62, 45, 59, 119], \
                 [116, 90, 156, 198, 373, 326]]",
                levels.len()
            ),
        )?;
    }
    let per_level = levels[0].len();
    for (i, level) in levels.iter().enumerate() {
        let n = level.len();
        if n == 0 || n % 2 != 0 || n / 2 > MAX_ANCHORS_PER_LEVEL {
            bad(
                format!("{key}[{i}]"),
                format!(
                    "has {n} values; give w, h pairs (2 to {} values) in input pixels",
                    2 * MAX_ANCHORS_PER_LEVEL
                ),
            )?;
        }
        if n != per_level {
            bad(
                format!("{key}[{i}]"),
                format!(
                    "has {} anchors but {key}[0] has {}; every level has the same number",
                    n / 2,
                    per_level / 2
                ),
            )?;
        }
        for (j, &v) in level.iter().enumerate() {
            within(format!("{key}[{i}][{j}]"), f64::from(v), 1e-3, 1e5)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> CameraConfig {
        CameraConfig {
            name: "top".into(),
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
            distortion: [0.0; 5],
            position: [0.0, 0.0, 1.0],
            orientation: [0.0, 1.0, 0.0, 0.0],
            fov_diagonal_deg: 78.0,
        }
    }

    fn check(cams: &[CameraConfig]) -> Result<(), ConfigProblem> {
        validate(
            cams,
            &CaptureConfig::default(),
            &LocalizationConfig::default(),
            &DetectorConfig::default(),
        )
    }

    #[test]
    fn accepts_a_good_camera() {
        assert_eq!(check(&[camera()]), Ok(()));
    }

    #[test]
    fn names_the_key_of_a_bad_camera_value() {
        let mut c = camera();
        c.fx = -1.0;
        let e = check(&[camera(), c]).unwrap_err();
        assert_eq!(e.key, "cameras[1].fx");

        let mut c = camera();
        c.orientation = [0.0, 0.0, 0.0, 2.0];
        let e = check(&[c]).unwrap_err();
        assert_eq!(e.key, "cameras[0].orientation");
        assert!(e.message.contains("unit quaternion"), "{}", e.message);

        let mut c = camera();
        c.distortion[3] = f64::NAN;
        assert_eq!(check(&[c]).unwrap_err().key, "cameras[0].distortion[3]");

        let mut c = camera();
        c.cx = 700.0;
        assert_eq!(check(&[c]).unwrap_err().key, "cameras[0].cx");
    }

    #[test]
    fn refuses_duplicate_names() {
        let e = check(&[camera(), camera()]).unwrap_err();
        assert_eq!(e.key, "cameras[1].name");
    }

    #[test]
    fn files_backend_needs_one_folder_per_camera() {
        let capture = CaptureConfig {
            backend: CaptureBackend::Files,
            ..CaptureConfig::default()
        };
        let e = validate(
            &[camera()],
            &capture,
            &LocalizationConfig::default(),
            &DetectorConfig::default(),
        )
        .unwrap_err();
        assert_eq!(e.key, "capture.folders");
    }

    #[test]
    fn anchors_are_validated_with_their_key() {
        let check_anchors = |anchors: Vec<Vec<f32>>| {
            let mut detector = DetectorConfig::default();
            detector.yolo.anchors = anchors;
            validate(
                &[camera()],
                &CaptureConfig::default(),
                &LocalizationConfig::default(),
                &detector,
            )
        };
        let default = DetectorConfig::default().yolo.anchors;
        assert_eq!(default.len(), 3);
        assert_eq!(check_anchors(default.clone()), Ok(()));
        let e = check_anchors(Vec::new()).unwrap_err();
        assert_eq!(e.key, "detector.yolo.anchors");
        let mut odd = default.clone();
        odd[1].pop();
        let e = check_anchors(odd).unwrap_err();
        assert_eq!(e.key, "detector.yolo.anchors[1]");
        assert!(e.message.contains("pairs"), "{}", e.message);
        let mut uneven = default.clone();
        uneven[2].truncate(4);
        let e = check_anchors(uneven).unwrap_err();
        assert_eq!(e.key, "detector.yolo.anchors[2]");
        assert!(e.message.contains("same number"), "{}", e.message);
        let mut negative = default.clone();
        negative[0][3] = -30.0;
        assert_eq!(
            check_anchors(negative).unwrap_err().key,
            "detector.yolo.anchors[0][3]"
        );
        let mut nan = default;
        nan[2][0] = f32::NAN;
        assert_eq!(
            check_anchors(nan).unwrap_err().key,
            "detector.yolo.anchors[2][0]"
        );
        let five = vec![vec![10.0, 13.0]; 5];
        assert_eq!(
            check_anchors(five).unwrap_err().key,
            "detector.yolo.anchors"
        );
    }

    #[test]
    fn the_raw_layout_is_spelled_v5_raw() {
        #[derive(Deserialize)]
        struct Wrapper {
            layout: YoloLayout,
        }
        let w: Wrapper = toml::from_str("layout = \"v5-raw\"").expect("parses");
        assert_eq!(w.layout, YoloLayout::V5Raw);
        let w: Wrapper = toml::from_str("layout = \"v8\"").expect("parses");
        assert_eq!(w.layout, YoloLayout::V8);
    }

    #[test]
    fn execution_providers_are_spelled_as_documented_and_default_to_cpu() {
        assert_eq!(
            YoloConfig::default().execution_provider,
            ExecutionProvider::Cpu
        );
        for p in ExecutionProvider::ALL {
            let y: YoloConfig = toml::from_str(&format!("execution_provider = \"{}\"", p.as_str()))
                .expect("parses");
            assert_eq!(y.execution_provider, p);
        }
        let e = toml::from_str::<YoloConfig>("execution_provider = \"gpu\"").unwrap_err();
        let msg = e.to_string();
        for name in ["gpu", "cpu", "cuda", "tensorrt", "openvino"] {
            assert!(msg.contains(name), "{msg}");
        }
    }
}

/// The vision sections of `config/sim.toml`, read without the whole file schema (the
/// stages' unit tests use the sim cameras; the whole file is validated by the config module).
#[cfg(test)]
#[derive(Debug, Deserialize)]
pub(crate) struct EmbeddedSimVision {
    /// `[[cameras]]`.
    #[serde(default)]
    pub cameras: Vec<CameraConfig>,
    /// `[localization]`.
    #[serde(default)]
    pub localization: LocalizationConfig,
}

/// The `[[cameras]]` and `[localization]` of `config/sim.toml`.
#[cfg(test)]
pub(crate) fn embedded_sim_vision() -> EmbeddedSimVision {
    toml::from_str(include_str!("../../config/sim.toml")).expect("config/sim.toml parses")
}
