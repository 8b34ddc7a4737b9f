//! The recording taps: what the inference, estimation and planner threads offer a
//! recorder ([`super::recorder`]), through bounded channels with `try_send` (a full
//! channel drops the sample: a slow recorder never slows a stage). A tap that is off
//! (no recorder) costs one branch.
//!
//! The 1 kHz loop has no tap: the planner thread, which reads the loop's statistics
//! (`LoopStats`: joint state, torques, TCP and its target, latency) through the loop's
//! handoff at every step, offers them at [`PlannerTap::RATE_HZ`], and the planned path of
//! each new motion once, when it starts ([`PlannerTap::offer_motion`]).
//! Rates are kept with [`Decimator`] (a time grid).

use crossbeam_channel::{Receiver, Sender, TrySendError};
use nalgebra::Vector3;

use crate::control::LoopStats;
use crate::gripper::GripperState;
use crate::object::ObjectClass;
use crate::plan::task::CurrentMotion;
pub use crate::record::{Decimator, MotionWatch, PREDICTION_S, PlannedPath};
use crate::vision::{Detection, ImageFrame};

/// Samples a channel holds before dropping (a few seconds of the fastest tap).
const CAPACITY: usize = 256;

/// One camera's part of a detected frame group.
#[derive(Debug, Clone)]
pub struct CameraSample {
    /// The camera's name.
    pub camera: String,
    /// Capture time (s, host monotonic).
    pub t: f64,
    /// The detector's boxes.
    pub detections: Vec<Detection>,
    /// The frame itself, when an image is due ([`VisionTap`]'s decimation).
    pub image: Option<ImageFrame>,
}

/// A frame group after detection (camera rate).
#[derive(Debug, Clone)]
pub struct VisionSample {
    /// One per camera, in `[[cameras]]` order.
    pub cameras: Vec<CameraSample>,
}

/// What one tracker shows after an update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackView {
    /// The class.
    pub class: ObjectClass,
    /// Estimated position (m, base frame).
    pub position: Vector3<f64>,
    /// Estimated velocity (m/s).
    pub velocity: Vector3<f64>,
    /// The tracker's prediction [`PREDICTION_S`] ahead of its estimate.
    pub predicted: Option<Vector3<f64>>,
    /// The covariance of the estimated position (m², base frame), where the tracker has
    /// one (`Tracker::position_covariance`).
    pub covariance: Option<nalgebra::Matrix3<f64>>,
}

/// The trackers after one detection batch.
#[derive(Debug, Clone)]
pub struct TrackSample {
    /// The batch's capture time (s, host monotonic).
    pub t: f64,
    /// Per measured class: measurement − the tracker's prediction at `t` (m).
    pub innovations: Vec<(ObjectClass, Vector3<f64>)>,
    /// Every class with an estimate.
    pub tracks: Vec<TrackView>,
    /// The planner's target class.
    pub target: Option<ObjectClass>,
}

/// The planner thread's state (decimated to [`PlannerTap::RATE_HZ`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerSample {
    /// Host monotonic time (s).
    pub t: f64,
    /// The loop's newest statistics.
    pub loop_stats: LoopStats,
    /// The hand.
    pub gripper: GripperState,
    /// The planned meeting point (m, base frame), while the planner has one.
    pub meeting_point: Option<Vector3<f64>>,
}

fn offer<T>(tx: &Option<Sender<T>>, sample: T) {
    if let Some(tx) = tx {
        match tx.try_send(sample) {
            Ok(()) | Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {}
        }
    }
}

/// The inference thread's tap: every detected group, with the images decimated.
pub struct VisionTap {
    tx: Option<Sender<VisionSample>>,
    image_hz: f64,
    images: Vec<Decimator>,
}

impl VisionTap {
    /// Whether a recorder listens.
    pub fn is_on(&self) -> bool {
        self.tx.is_some()
    }

    /// Offers a detected group (`frames[k]`, `detections[k]`: camera `k`'s).
    pub fn offer(&mut self, frames: &[ImageFrame], detections: &[Vec<Detection>]) {
        if self.tx.is_none() {
            return;
        }
        if self.images.len() < frames.len() {
            self.images
                .resize(frames.len(), Decimator::new(self.image_hz));
        }
        let cameras = frames
            .iter()
            .zip(detections)
            .enumerate()
            .map(|(k, (frame, detections))| {
                let t = frame.capture_time.as_secs_f64();
                let due = self.images[k].due(t);
                CameraSample {
                    camera: frame.camera.clone(),
                    t,
                    detections: detections.clone(),
                    image: due.then(|| frame.clone()),
                }
            })
            .collect();
        offer(&self.tx, VisionSample { cameras });
    }
}

/// The estimation thread's tap.
pub struct TrackTap {
    tx: Option<Sender<TrackSample>>,
}

impl TrackTap {
    /// Whether a recorder listens.
    pub fn is_on(&self) -> bool {
        self.tx.is_some()
    }
    /// Offers the trackers' state after a batch.
    pub fn offer(&self, sample: TrackSample) {
        offer(&self.tx, sample);
    }
}

/// A new planned path (or none), at host time `t` (s).
#[derive(Debug, Clone)]
pub struct PathSample {
    /// Host monotonic time (s).
    pub t: f64,
    /// The path ([`PlannedPath::none`] when the motion ended).
    pub path: PlannedPath,
}

/// The planner thread's tap.
pub struct PlannerTap {
    tx: Option<Sender<PlannerSample>>,
    rate: Decimator,
    paths: Option<Sender<PathSample>>,
    watch: MotionWatch,
}

impl PlannerTap {
    /// Samples per second at most (the recording's arm-state rate).
    pub const RATE_HZ: f64 = crate::record::ARM_STATE_HZ;

    /// Whether a recorder listens.
    pub fn is_on(&self) -> bool {
        self.tx.is_some()
    }
    /// Whether a sample at host time `t` (s) would pass (build it only then).
    pub fn due(&mut self, t: f64) -> bool {
        self.tx.is_some() && self.rate.due(t)
    }
    /// Offers the planner's state (call when [`due`](Self::due)).
    pub fn offer(&mut self, sample: PlannerSample) {
        offer(&self.tx, sample);
    }
    /// After a planner step at host time `host` and planner time `now` (s): offers the
    /// planned path of `motion` when it is a new motion (sampled then, once), an empty
    /// one when it ended.
    pub fn offer_motion(&mut self, host: f64, now: f64, motion: Option<CurrentMotion<'_>>) {
        if self.paths.is_some()
            && let Some(path) = self.watch.changed(now, motion)
        {
            offer(&self.paths, PathSample { t: host, path });
        }
    }
}

/// The stages' ends of the taps.
pub struct TapSenders {
    /// Inference.
    pub vision: VisionTap,
    /// Estimation.
    pub tracks: TrackTap,
    /// Planner.
    pub planner: PlannerTap,
}

impl TapSenders {
    /// Taps that are off (no recorder).
    pub fn off() -> Self {
        TapSenders {
            vision: VisionTap {
                tx: None,
                image_hz: 0.0,
                images: Vec::new(),
            },
            tracks: TrackTap { tx: None },
            planner: PlannerTap {
                tx: None,
                rate: Decimator::new(0.0),
                paths: None,
                watch: MotionWatch::default(),
            },
        }
    }
}

/// The recorder's ends.
pub struct TapReceivers {
    /// Detected frame groups.
    pub vision: Receiver<VisionSample>,
    /// Tracker updates.
    pub tracks: Receiver<TrackSample>,
    /// Planner state.
    pub planner: Receiver<PlannerSample>,
    /// Planned paths.
    pub paths: Receiver<PathSample>,
}

/// Taps that are on; images pass at most `image_hz` per camera.
pub fn taps(image_hz: f64) -> (TapSenders, TapReceivers) {
    let (vtx, vrx) = crossbeam_channel::bounded(CAPACITY);
    let (ttx, trx) = crossbeam_channel::bounded(CAPACITY);
    let (ptx, prx) = crossbeam_channel::bounded(CAPACITY);
    let (pathtx, pathrx) = crossbeam_channel::bounded(CAPACITY);
    (
        TapSenders {
            vision: VisionTap {
                tx: Some(vtx),
                image_hz,
                images: Vec::new(),
            },
            tracks: TrackTap { tx: Some(ttx) },
            planner: PlannerTap {
                tx: Some(ptx),
                rate: Decimator::new(PlannerTap::RATE_HZ),
                paths: Some(pathtx),
                watch: MotionWatch::default(),
            },
        },
        TapReceivers {
            vision: vrx,
            tracks: trx,
            planner: prx,
            paths: pathrx,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn frame(camera: &str, t: f64) -> ImageFrame {
        let mut f = ImageFrame::new_rgb8(camera, 2, 2);
        f.capture_time = Duration::from_secs_f64(t);
        f
    }

    #[test]
    fn images_are_decimated_per_camera_and_boxes_pass_every_frame() {
        let (mut tx, rx) = taps(5.0);
        for k in 0..30 {
            let t = 10.0 + k as f64 / 30.0;
            tx.vision.offer(
                &[frame("top", t), frame("side", t)],
                &[Vec::new(), Vec::new()],
            );
        }
        let samples: Vec<VisionSample> = rx.vision.try_iter().collect();
        assert_eq!(samples.len(), 30);
        let images = |k: usize| {
            samples
                .iter()
                .filter(|s| s.cameras[k].image.is_some())
                .count()
        };
        // 1 s at 30 fps (t = 10 … 10.967 s), 5 images a second on the grid 10.0, 10.2, …
        // 11.0 s with a quarter period of slack: the frame at 10.967 s is the sixth.
        assert_eq!((images(0), images(1)), (6, 6));
    }

    #[test]
    fn taps_that_are_off_send_nothing_and_a_full_tap_drops() {
        let mut off = TapSenders::off();
        assert!(!off.vision.is_on() && !off.tracks.is_on() && !off.planner.is_on());
        assert!(!off.planner.due(1.0));
        off.vision.offer(&[frame("top", 1.0)], &[Vec::new()]);
        let (mut tx, rx) = taps(5.0);
        let sample = |t| PlannerSample {
            t,
            loop_stats: LoopStats::default(),
            gripper: GripperState {
                opening: 1.0,
                moving: false,
                holding: false,
            },
            meeting_point: None,
        };
        for k in 0..(CAPACITY * 2) {
            if tx.planner.due(k as f64) {
                tx.planner.offer(sample(k as f64));
            }
        }
        assert_eq!(rx.planner.try_iter().count(), CAPACITY);
    }
}
