//! What the pipeline's stages report: counters (atomics, written by each stage's own
//! thread), the event log of faults and task steps (each event also goes to the log), and
//! the periodic status line of `graspd run`.
//!
//! Rates in the status line are differences of two snapshots over their time apart:
//! `rate = (n_now − n_then) / (t_now − t_then)` (per second).

use std::collections::VecDeque;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use super::outcomes::RunOutcomes;
use crate::control::LoopStats;
use crate::control::stats::{LatencyHistogram, LatencySummary};
use crate::gripper::GripperState;
use crate::object::ObjectClass;
use crate::plan::task::{ObjectTrack, TaskStatus};

/// Events kept for [`PipelineSnapshot::events`] (older ones are dropped; all were logged).
pub const EVENTS_KEPT: usize = 256;

/// What kind of thing happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// A camera returned an error instead of a frame.
    CameraError,
    /// A camera delivered no frame for `pipeline.camera_timeout_s`.
    CameraStopped,
    /// A stopped camera delivers frames again.
    CameraResumed,
    /// The detector failed on a frame.
    DetectorError,
    /// The estimate of the target became older than `pipeline.stale_after_s`.
    EstimateStale,
    /// A fresh estimate arrived after a stale one.
    EstimateFresh,
    /// A planner command that would have moved the arm toward a stale target was dropped.
    CommandBlocked,
    /// The control loop brought the arm to rest because of a fault.
    LoopFault,
    /// The gripper returned an error.
    GripperError,
    /// The planner's status changed (a task step began or ended).
    TaskStep,
    /// A stage thread ended while the pipeline was running.
    StageEnded,
    /// A stop was requested.
    Stopping,
    /// A person's request through `graspd ctl` (pause, resume, settings, a refused recovery).
    Operator,
    /// The loop left the rest state of a fault on request.
    Recovered,
}

impl EventKind {
    /// Whether the event is a fault (logged as a warning).
    pub fn is_fault(self) -> bool {
        !matches!(
            self,
            EventKind::CameraResumed
                | EventKind::EstimateFresh
                | EventKind::TaskStep
                | EventKind::Stopping
                | EventKind::Operator
                | EventKind::Recovered
        )
    }
}

/// One event.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineEvent {
    /// Host monotonic time (s).
    pub time_s: f64,
    /// The stage it came from (`capture`, `inference`, `estimation`, `planner`, `control`).
    pub stage: &'static str,
    /// What happened.
    pub kind: EventKind,
    /// The reason, in words.
    pub message: String,
}

/// Counters of one camera's capture thread.
#[derive(Debug, Default)]
pub struct CameraCounters {
    /// The camera's name.
    pub name: String,
    /// Frames delivered by the camera.
    pub frames: AtomicU64,
    /// Grabs that returned an error.
    pub errors: AtomicU64,
    /// Frames dropped because the queue to inference was full.
    pub queue_drops: AtomicU64,
    /// Frames replaced by a newer one before inference took them.
    pub skipped: AtomicU64,
    /// Frames in which the detector found at least one object.
    pub detected: AtomicU64,
    /// Host time (ns) of the last delivered frame (the pipeline's start before the first).
    pub last_frame_ns: AtomicU64,
    /// Whether the camera is reported stopped.
    pub stopped: AtomicBool,
}

/// Counters of the inference thread.
pub struct InferenceCounters {
    /// Top/side frame pairs detected and localized.
    pub pairs: AtomicU64,
    /// Frames dropped because no frame of the other camera was close enough in time.
    pub unpaired: AtomicU64,
    /// Frames on which the detector failed.
    pub detector_errors: AtomicU64,
    /// Classes seen by both cameras that could not be localized.
    pub localize_errors: AtomicU64,
    /// 3-D measurements produced.
    pub measurements: AtomicU64,
    /// Detection batches dropped because the queue to estimation was full.
    pub queue_drops: AtomicU64,
    /// Capture → measurement latency (ns).
    pub latency: Mutex<LatencyHistogram>,
    /// Detector time per frame (ns).
    pub detect_time: Mutex<LatencyHistogram>,
}

impl Default for InferenceCounters {
    fn default() -> Self {
        InferenceCounters {
            pairs: AtomicU64::new(0),
            unpaired: AtomicU64::new(0),
            detector_errors: AtomicU64::new(0),
            localize_errors: AtomicU64::new(0),
            measurements: AtomicU64::new(0),
            queue_drops: AtomicU64::new(0),
            latency: Mutex::new(LatencyHistogram::new()),
            detect_time: Mutex::new(LatencyHistogram::new()),
        }
    }
}

/// What the estimation thread publishes about its trackers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerSummary {
    /// The filter's short name.
    pub filter: &'static str,
    /// The target handed to the planner (host time), if any.
    pub target: Option<ObjectTrack>,
    /// Classes currently tracked (an estimate exists).
    pub tracked: [bool; 3],
    /// Measurements accepted / rejected by all trackers.
    pub accepted: u64,
    /// Rejected measurements.
    pub rejected: u64,
}

/// Everything the stages share for reporting.
pub struct Shared {
    /// Per camera, in `[[cameras]]` order.
    pub cameras: Vec<CameraCounters>,
    /// The inference thread's.
    pub inference: InferenceCounters,
    /// Detection batches the estimation thread received.
    pub batches: AtomicU64,
    tracker: Mutex<Option<TrackerSummary>>,
    /// Planner steps.
    pub planner_steps: AtomicU64,
    /// Planner commands dropped by the stale-target guard.
    pub blocked_commands: AtomicU64,
    planner_status: Mutex<PlannerReport>,
    loop_stats: Mutex<LoopStats>,
    events: Mutex<VecDeque<PipelineEvent>>,
    events_total: AtomicU64,
    outcomes: Mutex<RunOutcomes>,
}

/// The planner thread's state.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerReport {
    /// The planner's last status.
    pub status: TaskStatus,
    /// Whether the object handed to it is missing because the estimate is stale.
    pub object_stale: bool,
    /// Why the planner is no longer stepped (a loop fault), if it is not.
    pub paused: Option<String>,
    /// A person paused the task (`graspd ctl pause`).
    pub operator_paused: bool,
    /// A pause waits for the current step to end.
    pub pause_pending: bool,
    /// The hand's last reported state.
    pub gripper: Option<GripperState>,
}

impl Shared {
    /// Counters for cameras named `names`, last frame times starting at `start_ns`.
    pub fn new(names: &[String], start_ns: u64) -> Self {
        Shared {
            cameras: names
                .iter()
                .map(|n| CameraCounters {
                    name: n.clone(),
                    last_frame_ns: AtomicU64::new(start_ns),
                    ..CameraCounters::default()
                })
                .collect(),
            inference: InferenceCounters::default(),
            batches: AtomicU64::new(0),
            tracker: Mutex::new(None),
            planner_steps: AtomicU64::new(0),
            blocked_commands: AtomicU64::new(0),
            planner_status: Mutex::new(PlannerReport {
                status: TaskStatus::Waiting,
                object_stale: false,
                paused: None,
                operator_paused: false,
                pause_pending: false,
                gripper: None,
            }),
            loop_stats: Mutex::new(LoopStats::default()),
            events: Mutex::new(VecDeque::with_capacity(EVENTS_KEPT)),
            events_total: AtomicU64::new(0),
            outcomes: Mutex::new(RunOutcomes::default()),
        }
    }

    /// Records an event and logs it (faults as warnings).
    pub fn event(&self, stage: &'static str, kind: EventKind, message: String) {
        self.outcomes
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .record_event(kind, &message);
        if kind.is_fault() {
            tracing::warn!(stage, kind = ?kind, "{message}");
        } else {
            tracing::info!(stage, kind = ?kind, "{message}");
        }
        let mut events = self.events.lock().unwrap_or_else(|p| p.into_inner());
        if events.len() >= EVENTS_KEPT {
            events.pop_front();
        }
        events.push_back(PipelineEvent {
            time_s: crate::control::clock::now_ns() as f64 * 1e-9,
            stage,
            kind,
            message,
        });
        self.events_total.fetch_add(1, Ordering::Relaxed);
    }

    /// Records how a task ended (`Done` or `Aborted`; other statuses are ignored).
    pub fn task_ended(&self, status: &TaskStatus) {
        let mut o = self.outcomes.lock().unwrap_or_else(|p| p.into_inner());
        match status {
            TaskStatus::Done => o.placed += 1,
            TaskStatus::Aborted(why) => o.aborted.add(why),
            TaskStatus::Waiting | TaskStatus::Running(_) => {}
        }
    }

    /// What the run achieved so far.
    pub fn outcomes(&self) -> RunOutcomes {
        self.outcomes
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Publishes the loop's newest statistics (the planner thread's copy).
    pub fn set_loop_stats(&self, stats: LoopStats) {
        *self.loop_stats.lock().unwrap_or_else(|p| p.into_inner()) = stats;
    }

    /// The loop's newest statistics as last copied.
    pub fn loop_stats(&self) -> LoopStats {
        *self.loop_stats.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Publishes the trackers' state.
    pub fn set_tracker(&self, summary: TrackerSummary) {
        *self.tracker.lock().unwrap_or_else(|p| p.into_inner()) = Some(summary);
    }

    /// Updates the planner's report.
    pub fn update_planner(&self, f: impl FnOnce(&mut PlannerReport)) {
        f(&mut self
            .planner_status
            .lock()
            .unwrap_or_else(|p| p.into_inner()));
    }

    /// Records one capture → measurement latency and one detector time (ns).
    pub fn record_latency(&self, latency_ns: u64) {
        let mut h = self
            .inference
            .latency
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        h.record(latency_ns);
    }

    /// Records one detector run (ns).
    pub fn record_detect_time(&self, ns: u64) {
        let mut h = self
            .inference
            .detect_time
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        h.record(ns);
    }

    /// A consistent-enough copy of everything (each counter is read once).
    pub fn snapshot(&self) -> PipelineSnapshot {
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let i = &self.inference;
        PipelineSnapshot {
            time_s: crate::control::clock::now_ns() as f64 * 1e-9,
            cameras: self
                .cameras
                .iter()
                .map(|c| CameraSnapshot {
                    name: c.name.clone(),
                    frames: load(&c.frames),
                    errors: load(&c.errors),
                    queue_drops: load(&c.queue_drops),
                    skipped: load(&c.skipped),
                    detected: load(&c.detected),
                    stopped: c.stopped.load(Ordering::Relaxed),
                })
                .collect(),
            pairs: load(&i.pairs),
            unpaired: load(&i.unpaired),
            detector_errors: load(&i.detector_errors),
            localize_errors: load(&i.localize_errors),
            measurements: load(&i.measurements),
            detection_queue_drops: load(&i.queue_drops),
            latency: i.latency.lock().map(|h| h.summary()).unwrap_or_default(),
            detect_time: i
                .detect_time
                .lock()
                .map(|h| h.summary())
                .unwrap_or_default(),
            batches: load(&self.batches),
            tracker: *self.tracker.lock().unwrap_or_else(|p| p.into_inner()),
            planner_steps: load(&self.planner_steps),
            blocked_commands: load(&self.blocked_commands),
            planner: self
                .planner_status
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone(),
            loop_stats: self.loop_stats(),
            events: self
                .events
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .iter()
                .cloned()
                .collect(),
            events_total: load(&self.events_total),
        }
    }
}

/// One camera in a snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSnapshot {
    /// Name.
    pub name: String,
    /// Frames delivered.
    pub frames: u64,
    /// Grab errors.
    pub errors: u64,
    /// Frames dropped at the full queue.
    pub queue_drops: u64,
    /// Frames replaced before inference took them.
    pub skipped: u64,
    /// Frames with at least one detection.
    pub detected: u64,
    /// Reported stopped.
    pub stopped: bool,
}

/// Everything the pipeline reports, at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineSnapshot {
    /// Host monotonic time of the snapshot (s).
    pub time_s: f64,
    /// Per camera.
    pub cameras: Vec<CameraSnapshot>,
    /// Frame pairs detected.
    pub pairs: u64,
    /// Frames without a partner.
    pub unpaired: u64,
    /// Detector failures.
    pub detector_errors: u64,
    /// Localization failures.
    pub localize_errors: u64,
    /// 3-D measurements.
    pub measurements: u64,
    /// Batches dropped on the way to estimation.
    pub detection_queue_drops: u64,
    /// Capture → measurement latency.
    pub latency: LatencySummary,
    /// Detector time per frame.
    pub detect_time: LatencySummary,
    /// Batches the estimation thread received.
    pub batches: u64,
    /// The trackers' state.
    pub tracker: Option<TrackerSummary>,
    /// Planner steps.
    pub planner_steps: u64,
    /// Commands dropped by the stale-target guard.
    pub blocked_commands: u64,
    /// The planner's state.
    pub planner: PlannerReport,
    /// The loop's statistics (as last copied by the planner thread).
    pub loop_stats: LoopStats,
    /// The newest events (at most [`EVENTS_KEPT`]).
    pub events: Vec<PipelineEvent>,
    /// Events since start.
    pub events_total: u64,
}

impl PipelineSnapshot {
    /// Whether an event of `kind` whose message contains `text` was recorded.
    pub fn has_event(&self, kind: EventKind, text: &str) -> bool {
        self.events
            .iter()
            .any(|e| e.kind == kind && e.message.contains(text))
    }

    /// The status line: loop, cameras (rates since `previous`), inference, tracker, task.
    pub fn status_line(&self, previous: Option<&PipelineSnapshot>) -> String {
        let s = &self.loop_stats;
        let span = previous.map_or(0.0, |p| self.time_s - p.time_s);
        let rate = |now: u64, then: Option<u64>| match then {
            Some(t) if span > 0.0 => now.saturating_sub(t) as f64 / span,
            _ => f64::NAN,
        };
        let mut line = format!(
            "loop: {} ticks, {} misses (max {} in a row), latency p50 {:.0} µs p99 {:.0} µs max {:.0} µs, {:?}",
            s.ticks,
            s.deadline_misses,
            s.max_consecutive_misses,
            s.latency.p50_us,
            s.latency.p99_us,
            s.latency.max_us,
            s.mode
        );
        for (k, c) in self.cameras.iter().enumerate() {
            let before = previous.and_then(|p| p.cameras.get(k));
            line.push_str(&format!(
                " | {}: {:.1} fps, {:.1} det/s, {} dropped{}{}",
                c.name,
                rate(c.frames, before.map(|b| b.frames)),
                rate(c.detected, before.map(|b| b.detected)),
                c.queue_drops + c.skipped,
                if c.errors > 0 {
                    format!(", {} errors", c.errors)
                } else {
                    String::new()
                },
                if c.stopped { ", STOPPED" } else { "" }
            ));
        }
        line.push_str(&format!(
            " | inference: {} pairs, {} unpaired, {} detector errors, detector p50 {:.1} ms, capture→measurement p50 {:.1} ms p99 {:.1} ms",
            self.pairs,
            self.unpaired,
            self.detector_errors,
            self.detect_time.p50_us / 1e3,
            self.latency.p50_us / 1e3,
            self.latency.p99_us / 1e3
        ));
        match &self.tracker {
            Some(t) => {
                let tracked: Vec<&str> = ObjectClass::ALL
                    .iter()
                    .filter(|c| t.tracked[c.index()])
                    .map(|c| c.name())
                    .collect();
                line.push_str(&format!(
                    " | tracker {}: tracking [{}]",
                    t.filter,
                    tracked.join(", ")
                ));
                if let Some(target) = &t.target {
                    line.push_str(&format!(
                        ", target {} at ({:.3}, {:.3}, {:.3}) m, age {:.2} s",
                        target.class.name(),
                        target.position.x,
                        target.position.y,
                        target.position.z,
                        (self.time_s - target.t).max(0.0)
                    ));
                }
            }
            None => line.push_str(" | tracker: not started"),
        }
        let task = match &self.planner.status {
            TaskStatus::Waiting => "waiting".to_string(),
            TaskStatus::Running(step) => format!("running {step}"),
            TaskStatus::Done => "done".to_string(),
            TaskStatus::Aborted(why) => format!("aborted: {why}"),
        };
        line.push_str(&format!(" | task: {task}"));
        if self.planner.object_stale {
            line.push_str(" (estimate stale)");
        }
        if let Some(why) = &self.planner.paused {
            line.push_str(&format!(" (paused: {why})"));
        }
        line
    }
}

/// Limits how often a repeating fault is logged: the first occurrence, then at most one
/// report per `interval_s` with the count of occurrences in between.
#[derive(Debug, Clone, Copy)]
pub struct Throttle {
    interval_s: f64,
    last: Option<f64>,
    suppressed: u64,
}

impl Throttle {
    /// A throttle reporting at most once per `interval_s`.
    pub fn new(interval_s: f64) -> Self {
        Throttle {
            interval_s,
            last: None,
            suppressed: 0,
        }
    }

    /// Whether to report an occurrence at `now_s`; `Some(n)` with the occurrences
    /// suppressed since the last report.
    pub fn allow(&mut self, now_s: f64) -> Option<u64> {
        match self.last {
            Some(t) if now_s - t < self.interval_s => {
                self.suppressed += 1;
                None
            }
            _ => {
                self.last = Some(now_s);
                let n = self.suppressed;
                self.suppressed = 0;
                Some(n)
            }
        }
    }

    /// Forgets the last report (the fault cleared).
    pub fn reset(&mut self) {
        self.last = None;
        self.suppressed = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn throttle_reports_first_then_once_per_interval_with_counts() {
        let mut t = Throttle::new(1.0);
        assert_eq!(t.allow(0.0), Some(0));
        assert_eq!(t.allow(0.3), None);
        assert_eq!(t.allow(0.6), None);
        assert_eq!(t.allow(1.1), Some(2));
        t.reset();
        assert_eq!(t.allow(1.2), Some(0));
    }

    #[test]
    fn events_are_kept_bounded_and_findable() {
        let shared = Shared::new(&["top".into(), "side".into()], 0);
        for k in 0..(EVENTS_KEPT + 10) {
            shared.event("capture", EventKind::CameraError, format!("error {k}"));
        }
        let s = shared.snapshot();
        assert_eq!(s.events.len(), EVENTS_KEPT);
        assert_eq!(s.events_total, (EVENTS_KEPT + 10) as u64);
        assert!(s.has_event(
            EventKind::CameraError,
            &format!("error {}", EVENTS_KEPT + 9)
        ));
        assert!(!s.has_event(EventKind::CameraError, "error 0"));
        assert!(!s.has_event(EventKind::DetectorError, "error"));
    }

    #[test]
    fn status_line_has_rates_per_camera_and_the_task() {
        let shared = Shared::new(&["top".into(), "side".into()], 0);
        let mut before = shared.snapshot();
        shared.cameras[0].frames.store(30, Ordering::Relaxed);
        shared.cameras[0].detected.store(15, Ordering::Relaxed);
        shared.update_planner(|p| p.status = TaskStatus::Running("approach"));
        let mut now = shared.snapshot();
        before.time_s = 10.0;
        now.time_s = 11.0;
        let line = now.status_line(Some(&before));
        assert!(line.contains("top: 30.0 fps, 15.0 det/s"), "{line}");
        assert!(line.contains("side: 0.0 fps"), "{line}");
        assert!(line.contains("task: running approach"), "{line}");
        assert!(line.contains("tracker: not started"), "{line}");
    }
}
