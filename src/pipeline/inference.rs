//! The inference thread: detection on each camera's newest frame and localization of
//! every class at least two cameras see.
//!
//! Frames are grouped by capture time: the newest frame of every camera are localized
//! together when their capture times lie within `pipeline.pair_tolerance_s` of each other
//! (two cameras: `|t_T − t_S| ≤` the tolerance); otherwise the oldest one can never meet
//! closer partners (the other cameras' next frames are newer still) and is dropped as
//! unpaired. A frame replaced by a newer one of its camera before inference took it is
//! counted as skipped. Per class the highest-scoring box of each camera is localized
//! ([`crate::vision::Localizer`]: paper A eqs. 1–13 from the top and the side camera, or
//! calibrated triangulation from every camera that detected the class) with the
//! box-centre bias of the class's nominal shape removed
//! ([`localize_shape_corrected_views`]: a box centre is not the projection of the
//! object's centre); the measurement is stamped with the mean capture time of the group
//! (two cameras: `(t_T + t_S)/2`).
//!
//! A detector error skips the pair (counted, reported at most once a second): no
//! measurement is made from a frame the detector did not read, so the estimate ages and
//! the planner's guard takes over (see [`super::planner`]). The thread also watches every
//! camera's last frame time and reports a camera that stopped delivering.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use nalgebra::Vector3;

use super::channel::{DropOldestReceiver, DropOldestSender, recv_any};
use super::status::{EventKind, Shared, Throttle};
use super::tap::VisionTap;
use crate::control::clock;
use crate::object::ObjectClass;
use crate::vision::config::LocalizationMethod;
use crate::vision::frame::ImageFrame;
use crate::vision::localize::shape::localize_shape_corrected_views;
use crate::vision::{BoundingBox, Detection, Detector, LocalizeError, Localizer};

/// One 3-D measurement of an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// The class.
    pub class: ObjectClass,
    /// Position of the object's centre (m, base frame).
    pub position: Vector3<f64>,
}

/// The measurements of one group of frames (one frame a camera).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionBatch {
    /// Mean capture time of the group (s, host monotonic clock).
    pub t: f64,
    /// One per class seen by at least two cameras and localized.
    pub measurements: Vec<Measurement>,
}

/// Holds each camera's newest frame until the other cameras' frames close in time arrive.
#[derive(Debug)]
pub struct Pairer {
    pending: Vec<Option<ImageFrame>>,
    /// Frames replaced by a newer one of the same camera, per camera.
    pub skipped: Vec<u64>,
    /// Frames dropped without partners, per camera.
    pub unpaired: Vec<u64>,
}

fn seconds(frame: &ImageFrame) -> f64 {
    frame.capture_time.as_secs_f64()
}

impl Pairer {
    /// A pairer for `cameras` cameras.
    pub fn new(cameras: usize) -> Self {
        Pairer {
            pending: vec![None; cameras],
            skipped: vec![0; cameras],
            unpaired: vec![0; cameras],
        }
    }

    /// Offers camera `index`'s (0 = top, 1 = side, …) newest frame.
    pub fn offer(&mut self, index: usize, frame: ImageFrame) {
        if let Some(slot) = self.pending.get_mut(index)
            && slot.replace(frame).is_some()
        {
            self.skipped[index] += 1;
        }
    }

    /// One frame of every camera, in camera order, when all are pending within
    /// `tolerance_s` of each other; otherwise drops the oldest frame when the group is
    /// spread too far (it can never meet closer partners).
    pub fn take_set(&mut self, tolerance_s: f64) -> Option<Vec<ImageFrame>> {
        if self.pending.is_empty() || self.pending.iter().any(Option::is_none) {
            return None;
        }
        let times = self.pending.iter().flatten().map(seconds);
        let (mut oldest, mut t_min, mut t_max) = (0, f64::INFINITY, f64::NEG_INFINITY);
        for (i, t) in times.enumerate() {
            // Of equal times the first camera's frame counts as the older one.
            if t < t_min {
                (oldest, t_min) = (i, t);
            }
            t_max = t_max.max(t);
        }
        if t_max - t_min <= tolerance_s {
            return self.pending.iter_mut().map(Option::take).collect();
        }
        self.pending[oldest] = None;
        self.unpaired[oldest] += 1;
        None
    }
}

pub use crate::vision::detect::best_per_class;

/// Localizes every `allowed` class that at least two cameras detected (`detections[k]`:
/// camera `k`'s; paper A's method: the top and the side camera only).
pub fn localize_classes(
    localizer: &Localizer,
    detections: &[&[Detection]],
    allowed: &[bool; 3],
    points: &mut Vec<Vector3<f64>>,
) -> (Vec<Measurement>, Vec<(ObjectClass, LocalizeError)>) {
    let cameras = match localizer.method() {
        LocalizationMethod::Paper => 2,
        LocalizationMethod::Calibrated => localizer.camera_count(),
    };
    let best: Vec<_> = detections
        .iter()
        .take(cameras)
        .map(|d| best_per_class(d))
        .collect();
    let mut found = Vec::new();
    let mut failed = Vec::new();
    let mut views: Vec<(usize, BoundingBox)> = Vec::with_capacity(best.len());
    for class in ObjectClass::ALL {
        let i = class.index();
        views.clear();
        views.extend(
            best.iter()
                .enumerate()
                .filter_map(|(k, b)| b[i].map(|d| (k, d.bbox))),
        );
        if views.len() < 2 || !allowed[i] {
            continue;
        }
        // The box centres, corrected for the class shape's perspective bias.
        match localize_shape_corrected_views(localizer, class, &views, points) {
            Some(position) => found.push(Measurement { class, position }),
            None => failed.push((
                class,
                localizer
                    .localize_views(&views)
                    .err()
                    .unwrap_or(LocalizeError::NonFinite {
                        camera: localizer.top().name.clone(),
                    }),
            )),
        }
    }
    (found, failed)
}

/// What the inference thread needs.
pub struct InferenceStage {
    /// Frames of every camera (0 = top, 1 = side, …).
    pub frames: Vec<DropOldestReceiver<ImageFrame>>,
    /// The detector.
    pub detector: Box<dyn Detector>,
    /// The localizer over the cameras.
    pub localizer: Localizer,
    /// Classes to localize (by [`ObjectClass::index`]).
    pub allowed: [bool; 3],
    /// `pipeline.pair_tolerance_s`.
    pub pair_tolerance_s: f64,
    /// `pipeline.camera_timeout_s`.
    pub camera_timeout_s: f64,
    /// Batches to the estimation thread.
    pub out: DropOldestSender<DetectionBatch>,
    /// Detected groups (and decimated images) to a recorder.
    pub tap: VisionTap,
}

/// How long the thread waits for a frame before checking the cameras and the stop flag.
const POLL: Duration = Duration::from_millis(20);

impl InferenceStage {
    fn check_cameras(&self, shared: &Shared) {
        let now = clock::now_ns();
        let timeout_ns = (self.camera_timeout_s * 1e9) as u64;
        for c in &shared.cameras {
            let last = c.last_frame_ns.load(Ordering::Relaxed);
            if now.saturating_sub(last) > timeout_ns && !c.stopped.swap(true, Ordering::Relaxed) {
                let errors = c.errors.load(Ordering::Relaxed);
                shared.event(
                    "inference",
                    EventKind::CameraStopped,
                    format!(
                        "camera `{}` stopped delivering frames: none for {:.2} s ({errors} grab errors so far); \
                         no new measurements, the estimate will go stale",
                        c.name,
                        now.saturating_sub(last) as f64 * 1e-9
                    ),
                );
            }
        }
    }

    /// Detects every frame of the group; `None` (reported) when the detector fails on one.
    fn detect_set(
        &mut self,
        set: &[ImageFrame],
        shared: &Shared,
        throttle: &mut Throttle,
    ) -> Option<Vec<Vec<Detection>>> {
        let mut out: Vec<Vec<Detection>> = vec![Vec::new(); set.len()];
        for (k, frame) in set.iter().enumerate() {
            let started = clock::now_ns();
            match self.detector.detect(frame) {
                Ok(d) => {
                    shared.record_detect_time(clock::now_ns() - started);
                    if d.iter().any(|d| {
                        ObjectClass::ALL
                            .iter()
                            .any(|c| c.name() == d.class && self.allowed[c.index()])
                    }) && let Some(c) = shared.cameras.get(k)
                    {
                        c.detected.fetch_add(1, Ordering::Relaxed);
                    }
                    out[k] = d;
                }
                Err(e) => {
                    shared
                        .inference
                        .detector_errors
                        .fetch_add(1, Ordering::Relaxed);
                    if let Some(n) = throttle.allow(clock::now_ns() as f64 * 1e-9) {
                        let more = if n > 0 {
                            format!(" ({n} more since the last report)")
                        } else {
                            String::new()
                        };
                        shared.event(
                            "inference",
                            EventKind::DetectorError,
                            format!(
                                "detector failed on frame {} of camera `{}`: {e}{more}; the frames of this time are skipped",
                                frame.sequence, frame.camera
                            ),
                        );
                    }
                    return None;
                }
            }
        }
        throttle.reset();
        Some(out)
    }

    /// Runs until `stop` is set or the cameras' or the estimation's side is gone.
    pub fn run(mut self, shared: Arc<Shared>, stop: Arc<AtomicBool>) {
        let mut pairer = Pairer::new(self.frames.len());
        let mut throttle = Throttle::new(1.0);
        let mut points = Vec::with_capacity(64);
        while !stop.load(Ordering::Relaxed) {
            match recv_any(&self.frames, POLL) {
                Ok(Some((i, frame))) => pairer.offer(i, frame),
                Ok(None) => {}
                Err(_) => break,
            }
            for (i, rx) in self.frames.iter().enumerate() {
                while let Ok(Some(frame)) = rx.try_recv() {
                    pairer.offer(i, frame);
                }
            }
            self.check_cameras(&shared);
            let set = pairer.take_set(self.pair_tolerance_s);
            for (c, skipped) in shared.cameras.iter().zip(&pairer.skipped) {
                c.skipped.store(*skipped, Ordering::Relaxed);
            }
            shared
                .inference
                .unpaired
                .store(pairer.unpaired.iter().sum(), Ordering::Relaxed);
            let Some(set) = set else { continue };
            let Some(detections) = self.detect_set(&set, &shared, &mut throttle) else {
                continue;
            };
            self.tap.offer(&set, &detections);
            let per_camera: Vec<&[Detection]> = detections.iter().map(Vec::as_slice).collect();
            let (measurements, failed) =
                localize_classes(&self.localizer, &per_camera, &self.allowed, &mut points);
            for (class, e) in &failed {
                tracing::debug!("{}: not localized: {e}", class.name());
            }
            let i = &shared.inference;
            i.pairs.fetch_add(1, Ordering::Relaxed);
            i.localize_errors
                .fetch_add(failed.len() as u64, Ordering::Relaxed);
            i.measurements
                .fetch_add(measurements.len() as u64, Ordering::Relaxed);
            let newest = set.iter().map(seconds).fold(f64::NEG_INFINITY, f64::max);
            let mean = set.iter().map(seconds).sum::<f64>() / set.len() as f64;
            shared.record_latency(clock::now_ns().saturating_sub((newest * 1e9) as u64));
            let sent = self.out.send(DetectionBatch {
                t: mean,
                measurements,
            });
            i.queue_drops.store(self.out.dropped(), Ordering::Relaxed);
            if sent.is_err() {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::vision::BoundingBox;

    fn frame(camera: &str, t: f64) -> ImageFrame {
        let mut f = ImageFrame::new_rgb8(camera, 1, 1);
        f.capture_time = Duration::from_secs_f64(t);
        f
    }

    #[test]
    fn pairs_frames_close_in_time_and_drops_the_older_otherwise() {
        let mut p = Pairer::new(2);
        p.offer(0, frame("top", 1.000));
        assert!(p.take_set(0.01).is_none(), "no side frame yet");
        p.offer(1, frame("side", 1.030));
        assert!(p.take_set(0.01).is_none());
        assert_eq!(p.unpaired, [1, 0], "the older top frame is dropped");
        p.offer(0, frame("top", 1.033));
        let Ok([a, b]) = <[ImageFrame; 2]>::try_from(p.take_set(0.01).expect("a pair")) else {
            panic!("two frames");
        };
        assert_eq!((a.camera.as_str(), b.camera.as_str()), ("top", "side"));
        p.offer(1, frame("side", 2.0));
        p.offer(1, frame("side", 2.1));
        assert_eq!(p.skipped, [0, 1]);
    }

    fn det(class: &str, score: f32, b: BoundingBox) -> Detection {
        Detection {
            class: class.into(),
            class_id: 0,
            score,
            bbox: b,
        }
    }

    #[test]
    fn localizes_each_class_seen_by_both_cameras() {
        let config = Config::embedded_sim().expect("sim");
        let localizer = Localizer::new(&config.cameras, &config.localization).expect("two cameras");
        // Project a point through both cameras and detect boxes around its pixels.
        let p = Vector3::new(0.7, 0.3, 0.04);
        let box_at = |uv: nalgebra::Vector2<f64>| BoundingBox::from_centre(uv.x, uv.y, 20.0, 20.0);
        let top_uv = localizer.top().project(&p).expect("seen from the top");
        let side_uv = localizer.side().project(&p).expect("seen from the side");
        let top = vec![
            det("orange", 0.5, box_at(top_uv)),
            det("orange", 0.2, BoundingBox::new(0.0, 0.0, 5.0, 5.0)),
            det("bowl", 0.9, BoundingBox::new(10.0, 10.0, 30.0, 30.0)),
            det("cup", 0.9, BoundingBox::new(10.0, 10.0, 30.0, 30.0)),
        ];
        let side = vec![det("orange", 0.7, box_at(side_uv))];
        let mut points = Vec::new();
        let (found, failed) = localize_classes(&localizer, &[&top, &side], &[true; 3], &mut points);
        assert!(failed.is_empty(), "{failed:?}");
        assert_eq!(found.len(), 1, "only the orange is in both views");
        assert_eq!(found[0].class, ObjectClass::Orange);
        assert!(
            (found[0].position - p).norm() < 0.005,
            "{}",
            found[0].position
        );
        let (found, _) = localize_classes(
            &localizer,
            &[&top, &side],
            &[false, true, true],
            &mut points,
        );
        assert!(found.is_empty(), "orange not allowed");
    }

    #[test]
    fn groups_the_frames_of_three_cameras_by_capture_time() {
        let mut p = Pairer::new(3);
        p.offer(0, frame("a", 1.000));
        p.offer(1, frame("b", 1.004));
        assert!(p.take_set(0.01).is_none(), "camera c has no frame yet");
        p.offer(2, frame("c", 1.050));
        assert!(p.take_set(0.01).is_none());
        assert_eq!(p.unpaired, [1, 0, 0], "the oldest frame (a) is dropped");
        p.offer(0, frame("a", 1.052));
        assert!(p.take_set(0.01).is_none());
        assert_eq!(p.unpaired, [1, 1, 0], "then b's, now the oldest");
        p.offer(1, frame("b", 1.049));
        let set = p.take_set(0.01).expect("three frames within 10 ms");
        let names: Vec<&str> = set.iter().map(|f| f.camera.as_str()).collect();
        assert_eq!(names, ["a", "b", "c"]);
        assert!(p.take_set(0.01).is_none(), "taken");
    }

    #[test]
    fn a_third_camera_replaces_a_camera_that_missed_the_object() {
        let mut cameras = crate::vision::config::embedded_sim_vision().cameras;
        let (eye, target) = (Vector3::new(1.45, 0.2, 0.8), Vector3::new(0.65, 0.3, 0.05));
        cameras.push(crate::vision::config::CameraConfig {
            name: "east".into(),
            position: eye.into(),
            orientation: crate::vision::camera::look_at(&eye, &target, &Vector3::z())
                .expect("not degenerate"),
            ..cameras[1].clone()
        });
        let config = Config::embedded_sim().expect("sim");
        let localizer = Localizer::new(&cameras, &config.localization).expect("three cameras");
        let p = Vector3::new(0.7, 0.3, 0.04);
        let box_at = |k: usize| {
            let uv = localizer
                .camera(k)
                .and_then(|c| c.project(&p))
                .expect("seen");
            vec![det(
                "orange",
                0.8,
                BoundingBox::from_centre(uv.x, uv.y, 20.0, 20.0),
            )]
        };
        let (top, east) = (box_at(0), box_at(2));
        let mut points = Vec::new();
        // The side camera saw nothing: top and east localize the orange.
        let (found, failed) =
            localize_classes(&localizer, &[&top, &[], &east], &[true; 3], &mut points);
        assert!(failed.is_empty(), "{failed:?}");
        assert_eq!(found.len(), 1);
        assert!(
            (found[0].position - p).norm() < 0.005,
            "{}",
            found[0].position
        );
        // Seen by one camera only: nothing.
        let (found, failed) =
            localize_classes(&localizer, &[&top, &[], &[]], &[true; 3], &mut points);
        assert!(found.is_empty() && failed.is_empty());
    }

    #[test]
    fn best_box_ignores_nan_scores() {
        let b = BoundingBox::new(0.0, 0.0, 1.0, 1.0);
        let dets = [det("bottle", f32::NAN, b), det("bottle", 0.3, b)];
        let best = best_per_class(&dets);
        assert_eq!(
            best[ObjectClass::Bottle.index()].map(|d| d.score),
            Some(0.3)
        );
        assert!(best[ObjectClass::Orange.index()].is_none());
    }
}
