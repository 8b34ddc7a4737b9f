//! Recordings: everything the daemon sees and does, in an MCAP file (the ROS 2 bag
//! format) that opens in Foxglove and PlotJuggler.
//!
//! - [`mcap`]: the file format (writer), from the public specification; no dependency.
//!   Chunks are not compressed (images are JPEG already).
//! - [`topics`]: the topics — Foxglove's well-known schemas (`foxglove.FrameTransforms`,
//!   `foxglove.SceneUpdate`, `foxglove.CompressedImage`, `foxglove.ImageAnnotations`,
//!   `foxglove.CameraCalibration`) and plain JSON series — built from the stages' plain data.
//! - [`replay`]: reading a recording back and summarizing it (`graspd replay`).
//! - [`live`]: the same topics live, as a Foxglove WebSocket server (`graspd run --viewer`).
//!
//! Who samples what at which rate (`graspd run --record FILE`; the recorder thread of
//! `crate::pipeline::recorder`, never the 1 kHz loop):
//!
//! | topic | schema | rate |
//! |---|---|---|
//! | `/tf` | foxglove.FrameTransforms | 50 Hz (arm: `panda_link0…7`, `panda_hand`, `tcp`, `tcp_target`) + 1 Hz (cameras) |
//! | `/arm/tcp` | graspd.ArmTcp (measured vs desired TCP pose) | 100 Hz |
//! | `/arm/joints` | graspd.ArmJoints (q, q̇, commanded τ) | 100 Hz |
//! | `/control/loop` | graspd.ControlLoop (latency p50/p99/max, misses, mode) | 10 Hz |
//! | `/scene/arm` | foxglove.SceneUpdate (capsules locked to the link frames) | 1 Hz |
//! | `/scene/cameras` | foxglove.SceneUpdate (frustums) | 1 Hz |
//! | `/camera/<name>/calibration` | foxglove.CameraCalibration | 1 Hz |
//! | `/camera/<name>/image` | foxglove.CompressedImage (JPEG, quality 80) | 5 Hz per camera |
//! | `/camera/<name>/annotations` | foxglove.ImageAnnotations (boxes, class, score) | every detected frame pair (camera rate) |
//! | `/scene/objects` | foxglove.SceneUpdate (estimate, 3σ ellipsoid of the tracker's covariance, recorded as metadata `covariance_m2`, 1 s prediction) | every tracker update (camera rate) |
//! | `/tracker/innovation` | graspd.TrackerInnovation | every measurement |
//! | `/scene/plan` | foxglove.SceneUpdate (meeting point, set-point trail, planned path) | 10 Hz |
//! | `/gripper/state` | graspd.Gripper (opening 0–1, moving, holding) | 50 Hz |
//! | `/task/events` | graspd.TaskEvent (task steps, pipeline events) | as they happen |

pub mod live;
pub mod mcap;
pub mod replay;
pub mod topics;

pub use mcap::{McapError, McapWriter};
pub use replay::{ReadError, RecordingSummary, Stopped, TopicSummary, summarize};
pub use topics::{ObjectView, TopicWriter};

use crate::plan::task::CurrentMotion;

/// `/tf` arm frames per second.
pub const ARM_FRAMES_HZ: f64 = 50.0;
/// `/arm/tcp` and `/arm/joints` samples per second.
pub const ARM_STATE_HZ: f64 = 100.0;
/// `/control/loop` samples per second.
pub const LOOP_STATS_HZ: f64 = 10.0;
/// Images per second and camera.
pub const IMAGE_HZ: f64 = 5.0;
/// Horizon of the recorded prediction of each object (s; paper B's 1 s).
pub const PREDICTION_S: f64 = 1.0;
/// `/scene/plan` updates per second.
pub const PLAN_HZ: f64 = 10.0;
/// `/gripper/state` samples per second.
pub const GRIPPER_HZ: f64 = 50.0;
/// `/scene/arm`, `/scene/cameras`, camera calibrations and frames per second.
pub const STATIC_HZ: f64 = 1.0;

/// A rate limiter on a time grid: a sample passes when its time reaches the next grid
/// time (less a quarter period of slack for jitter) and the grid advances one period, so
/// the average rate is the nominal one whenever the source is faster; after a gap longer
/// than a period the grid restarts at the sample (no burst of catch-up samples).
#[derive(Debug, Clone, Copy)]
pub struct Decimator {
    period_s: f64,
    next: f64,
}

impl Decimator {
    /// At most `hz` a second (`hz` ≤ 0 or not finite: never).
    pub fn new(hz: f64) -> Self {
        Decimator {
            period_s: if hz > 0.0 && hz.is_finite() {
                1.0 / hz
            } else {
                f64::INFINITY
            },
            next: f64::NEG_INFINITY,
        }
    }

    /// Whether a sample at `t` (s) passes.
    pub fn due(&mut self, t: f64) -> bool {
        if !self.period_s.is_finite() || !t.is_finite() || t + 0.25 * self.period_s < self.next {
            return false;
        }
        self.next = if t - self.next > self.period_s {
            t + self.period_s
        } else {
            self.next + self.period_s
        };
        true
    }
}

/// Seconds of set-points kept in the `/scene/plan` trail.
pub const TRAIL_S: f64 = 3.0;

/// The recent set-points (the path being followed), 1 mm apart at least, the last
/// [`TRAIL_S`] seconds.
#[derive(Debug, Clone, Default)]
pub struct SetpointTrail {
    points: std::collections::VecDeque<(f64, nalgebra::Vector3<f64>)>,
}

impl SetpointTrail {
    /// Adds the set-point `p` at time `t` (s).
    pub fn push(&mut self, t: f64, p: nalgebra::Vector3<f64>) {
        if self
            .points
            .back()
            .is_none_or(|(_, last)| (last - p).norm() > 1e-3)
        {
            self.points.push_back((t, p));
        }
        while self.points.front().is_some_and(|(t0, _)| *t0 < t - TRAIL_S) {
            self.points.pop_front();
        }
    }

    /// The points, oldest first.
    pub fn points(&self) -> Vec<nalgebra::Vector3<f64>> {
        self.points.iter().map(|(_, p)| *p).collect()
    }
}

/// Spacing of the points of a planned path in motion time (s) …
pub const PATH_STEP_S: f64 = 0.02;
/// … and at most this many points (a longer motion is sampled more sparsely).
pub const PATH_POINTS: usize = 250;

/// The planned path of the motion the planner streams: the TCP positions its set-points
/// will take, from its start to its goal (m, base frame), drawn in `/scene/plan` beside the
/// set-points already sent ([`SetpointTrail`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPath {
    /// Planner time the motion started at (s).
    pub start_s: f64,
    /// Its duration (s).
    pub duration_s: f64,
    /// Its set-point positions every [`PATH_STEP_S`] (at most [`PATH_POINTS`]), the
    /// start and the goal included; empty: no motion is streamed now.
    pub points: Vec<nalgebra::Vector3<f64>>,
}

impl PlannedPath {
    /// The path of `m` (sampled once, when the motion starts).
    pub fn of(m: &CurrentMotion<'_>) -> Self {
        let duration = m.motion.duration().max(0.0);
        let steps = ((duration / PATH_STEP_S).ceil() as usize).clamp(1, PATH_POINTS - 1);
        let points = (0..=steps)
            .map(|k| {
                let t = duration * k as f64 / steps as f64;
                m.motion.point(t, m.start_s + t).target.position
            })
            .collect();
        PlannedPath {
            start_s: m.start_s,
            duration_s: duration,
            points,
        }
    }

    /// No motion.
    pub fn none() -> Self {
        PlannedPath {
            start_s: 0.0,
            duration_s: 0.0,
            points: Vec::new(),
        }
    }
}

/// Watches a planner's [`CurrentMotion`] and gives its [`PlannedPath`] when a new motion
/// starts, and an empty one when it ends (or the planner streams none): the path is sampled
/// once per motion, not every step.
#[derive(Debug, Clone, Default)]
pub struct MotionWatch {
    /// `(serial, start bits)` of the motion shown; `None`: none shown.
    shown: Option<(u64, u64)>,
}

impl MotionWatch {
    /// At planner time `now` (s) with the planner's `motion`: the path to show now, if it
    /// changed.
    pub fn changed(&mut self, now: f64, motion: Option<CurrentMotion<'_>>) -> Option<PlannedPath> {
        let running = motion.filter(|m| now <= m.start_s + m.motion.duration());
        let id = running.map(|m| (m.serial, m.start_s.to_bits()));
        if id == self.shown {
            return None;
        }
        self.shown = id;
        Some(running.map_or_else(PlannedPath::none, |m| PlannedPath::of(&m)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_decimator_keeps_the_nominal_rate_through_jitter_and_restarts_after_a_gap() {
        let mut d = Decimator::new(100.0);
        // A 200 Hz source with ±1 ms jitter for 10 s: 1000 samples pass.
        let passed = (0..2000)
            .filter(|k| {
                let jitter = if k % 3 == 0 { 0.001 } else { -0.0007 };
                d.due(*k as f64 * 0.005 + jitter)
            })
            .count();
        assert!((999..=1001).contains(&passed), "{passed}");
        // After a 5 s gap the grid restarts: no burst of catch-up samples.
        let burst = (0..10).filter(|k| d.due(15.0 + *k as f64 * 0.0005)).count();
        assert_eq!(burst, 1);
        assert!(!Decimator::new(0.0).due(1.0));
    }

    #[test]
    fn a_planned_path_runs_from_the_motions_start_to_its_goal_and_is_sampled_once() {
        use crate::plan::moves::Move;
        use crate::plan::segment::Segment;
        use nalgebra::{UnitQuaternion, Vector3};
        let q = UnitQuaternion::identity();
        let (a, b) = (Vector3::new(0.3, 0.0, 0.4), Vector3::new(0.5, 0.2, 0.2));
        let m = Move::Segment(Segment::new(a, q, b, q, 0.2, 1.0, 0.5));
        let motion = |serial, start_s| CurrentMotion {
            serial,
            start_s,
            motion: &m,
        };
        let mut watch = MotionWatch::default();
        let path = watch.changed(10.0, Some(motion(1, 10.0))).expect("new");
        assert_eq!((path.start_s, path.duration_s), (10.0, m.duration()));
        assert!((path.points[0] - a).norm() < 1e-12);
        assert!((path.points[path.points.len() - 1] - b).norm() < 1e-12);
        let steps = (m.duration() / PATH_STEP_S).ceil() as usize;
        assert_eq!(path.points.len(), steps + 1);
        // Along the segment, in order.
        assert!(
            path.points
                .windows(2)
                .all(|w| (w[1] - a).norm() >= (w[0] - a).norm())
        );
        // The same motion: nothing new; after its end: an empty path, once.
        assert_eq!(watch.changed(10.5, Some(motion(1, 10.0))), None);
        let end = 10.0 + m.duration() + 0.01;
        assert_eq!(
            watch.changed(end, Some(motion(1, 10.0))),
            Some(PlannedPath::none())
        );
        assert_eq!(watch.changed(end + 1.0, Some(motion(1, 10.0))), None);
        assert!(watch.changed(20.0, Some(motion(2, 20.0))).is_some());
        assert_eq!(watch.changed(20.1, None), Some(PlannedPath::none()));
        // A long motion keeps at most PATH_POINTS points.
        let far = Move::Segment(Segment::new(a, q, b, q, 0.001, 1.0, 0.5));
        let long = PlannedPath::of(&CurrentMotion {
            serial: 1,
            start_s: 0.0,
            motion: &far,
        });
        assert_eq!(long.points.len(), PATH_POINTS);
        assert!((long.points[PATH_POINTS - 1] - b).norm() < 1e-12);
    }

    #[test]
    fn the_trail_keeps_three_seconds_of_distinct_points() {
        let mut trail = SetpointTrail::default();
        for k in 0..1000 {
            let t = k as f64 * 0.01;
            // Moves 1 cm a tick for 5 s, then holds.
            let x = (k.min(500)) as f64 * 0.01;
            trail.push(t, nalgebra::Vector3::new(x, 0.0, 0.0));
        }
        let points = trail.points();
        assert!(
            points.is_empty() || points.len() == 1,
            "held for 5 s: {}",
            points.len()
        );
        let mut trail = SetpointTrail::default();
        for k in 0..500 {
            trail.push(
                k as f64 * 0.01,
                nalgebra::Vector3::new(k as f64 * 0.01, 0.0, 0.0),
            );
        }
        assert!((300..=301).contains(&trail.points().len()));
    }
}
