//! `graspd sim … --record FILE`: one batch trial on the virtual clock, recorded through
//! [`TrialObserver`]. Times are simulated seconds after the recording's start (wall clock
//! at start, so viewers show a date).
//!
//! The batch trials model the cameras (projected boxes, their errors and latencies) but
//! render no images: a trial's recording has the arm, the cameras' frames and frustums,
//! the object (true position, the tracker's estimate and its 1 s prediction), the meeting
//! point, the set-point trail and the planned path of each motion, the hand, the loop's statistics and the task steps —
//! no camera images, boxes or innovations (`graspd run --record` has those). Rates as in
//! [`crate::record`], of simulated time.

use std::io::Write;

use super::trial::{TrialObserver, TrialTick};
use crate::model::PandaModel;
use crate::record::{
    self, Decimator, McapError, MotionWatch, ObjectView, PlannedPath, SetpointTrail, TopicWriter,
};
use crate::vision::config::CameraConfig;

/// Records a trial.
pub struct TrialRecorder<W: Write> {
    out: TopicWriter<W>,
    model: PandaModel,
    cameras: Vec<CameraConfig>,
    epoch_ns: u64,
    arm: Decimator,
    frames: Decimator,
    gripper: Decimator,
    loop_stats: Decimator,
    fixed: Decimator,
    plan: Decimator,
    trail: SetpointTrail,
    watch: MotionWatch,
    path: PlannedPath,
    phase: &'static str,
    error: Option<McapError>,
}

impl<W: Write> TrialRecorder<W> {
    /// Starts the file.
    pub fn new(out: W, model: PandaModel, cameras: Vec<CameraConfig>) -> Result<Self, McapError> {
        let epoch_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        Ok(TrialRecorder {
            out: TopicWriter::new(out)?,
            model,
            cameras,
            epoch_ns,
            arm: Decimator::new(record::ARM_STATE_HZ),
            frames: Decimator::new(record::ARM_FRAMES_HZ),
            gripper: Decimator::new(record::GRIPPER_HZ),
            loop_stats: Decimator::new(record::LOOP_STATS_HZ),
            fixed: Decimator::new(record::STATIC_HZ),
            plan: Decimator::new(record::PLAN_HZ),
            trail: SetpointTrail::default(),
            watch: MotionWatch::default(),
            path: PlannedPath::none(),
            phase: "",
            error: None,
        })
    }

    fn ns(&self, t: f64) -> u64 {
        self.epoch_ns + (t.max(0.0) * 1e9) as u64
    }

    /// Records an event at simulated time `t` (the trial's outcome, say).
    pub fn event(&mut self, t: f64, stage: &str, kind: &str, message: &str) {
        if self.error.is_none() {
            let ns = self.ns(t);
            self.error = self.out.event(ns, stage, kind, message).err();
        }
    }

    /// Writes the summary; the messages written, or the first write error.
    pub fn finish(self) -> Result<u64, McapError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let n = self.out.message_count();
        self.out.finish()?;
        Ok(n)
    }

    fn write(&mut self, tick: &TrialTick<'_>) -> Result<(), McapError> {
        let (t, s) = (tick.now, tick.stats);
        let ns = self.ns(t);
        if tick.phase != self.phase {
            let message = format!("task: {} → {}", self.phase_or_start(), tick.phase);
            self.out.event(ns, "planner", "TaskStep", &message)?;
            self.phase = tick.phase;
        }
        if self.fixed.due(t) {
            self.out.arm_scene(ns)?;
            self.out.cameras(ns, &self.cameras)?;
        }
        if self.arm.due(t) {
            self.out.arm_state(ns, s)?;
            self.trail
                .push(t, nalgebra::Vector3::from(s.target_position));
        }
        if self.frames.due(t) {
            self.out.arm_frames(ns, s, &self.model)?;
        }
        if self.gripper.due(t) {
            self.out.gripper(ns, &tick.gripper)?;
        }
        if self.loop_stats.due(t) {
            self.out.loop_stats(ns, s)?;
        }
        if let Some(path) = self.watch.changed(t, tick.motion) {
            self.path = path;
        }
        if self.plan.due(t) {
            self.out
                .plan(ns, tick.meeting_point, &self.trail.points(), &self.path)?;
        }
        if tick.tracker_updated {
            let (class, truth) = tick.object;
            let view = tick.track.map(|track| ObjectView {
                class,
                position: track.predict(t),
                velocity: track.velocity,
                predicted: Some(track.predict(t + record::PREDICTION_S)),
                covariance: tick.tracker.and_then(|t| t.position_covariance()),
                covariance_source: "tracker",
                target: true,
                truth: Some(truth),
            });
            self.out.objects(ns, view.as_slice())?;
        }
        Ok(())
    }

    fn phase_or_start(&self) -> &'static str {
        if self.phase.is_empty() {
            "start"
        } else {
            self.phase
        }
    }
}

impl<W: Write> TrialObserver for TrialRecorder<W> {
    fn tick(&mut self, tick: &TrialTick<'_>) {
        if self.error.is_none() {
            self.error = self.write(tick).err();
        }
    }
}
