//! [`Pipeline`]: starts every stage thread, reports their counters, and stops them in order.
//!
//! Start order: the 1 kHz control thread first (its real-time setup can refuse the start;
//! once it runs it holds the arm where it is), then the simulated world, the capture
//! threads, inference, estimation, and last the planner.
//!
//! Stop order: the planner first (no new commands), then the control loop brings the arm
//! to rest and holds it until it ends, then every other stage.
//!
//! ```text
//!  capture[top] ─┐ drop-oldest          drop-oldest            handoff            handoff
//!  capture[side]─┴──────────► inference ──────────► estimation ─────► planner ─────► control (1 kHz)
//!        ▲                                                              │  └─► gripper
//!        └──────── world snapshots ◄──── sim world ◄── loop stats ──────┘
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use nalgebra::Isometry3;

use super::capture::{CameraSource, run_capture};
use super::channel::drop_oldest;
use super::config::{PipelineConfig, ThreadsConfig};
use super::estimation::{ClassTrackers, run_estimation};
use super::inference::InferenceStage;
use super::operator::{Operator, operator_channel};
use super::planner::{PlannerEnd, PlannerStage};
use super::status::{EventKind, PipelineSnapshot, Shared};
use super::tap::{TapSenders, TrackTap, VisionTap};
use super::threads::spawn_stage;
use crate::control::clock;
use crate::control::handoff::{HandoffWriter, handoff};
use crate::control::realtime::{RealtimeError, RealtimeReport, spawn_control};
use crate::control::{ControlConfig, ControlLoop, LoopEnd, LoopError, LoopStats};
use crate::gripper::Gripper;
use crate::model::PandaModel;
use crate::plan::task::{ObjectTrack, TaskPlanner};
use crate::robot::RobotDriver;
use crate::robot::config::RobotConfig;
use crate::sim::world::World;
use crate::sim::world_thread::{HandView, SharedSimGripper, WorldModel, WorldPublisher};
use crate::vision::{CameraError, DetectError, Detector, LocalizeError, Localizer};

/// Why the pipeline could not be built or started.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// The control loop could not be created.
    #[error(transparent)]
    Loop(#[from] LoopError),
    /// Real-time scheduling was required but is not available.
    #[error(transparent)]
    Realtime(#[from] RealtimeError),
    /// A camera could not be opened.
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// The detector could not be created.
    #[error(transparent)]
    Detector(#[from] DetectError),
    /// The localizer could not be created.
    #[error(transparent)]
    Localize(#[from] LocalizeError),
    /// A thread could not be started.
    #[error("cannot start the {stage} thread: {source}")]
    Spawn {
        /// The stage.
        stage: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The control thread did not report its real-time setup.
    #[error("the control thread did not start within 5 s")]
    ControlStart,
    /// The configuration asks for something this build or pipeline cannot do.
    #[error("{key} = {value}: {why}")]
    Unsupported {
        /// Dotted key.
        key: &'static str,
        /// Its value.
        value: String,
        /// What to do instead.
        why: String,
    },
}

/// The simulated world's parts (sim backends only).
pub struct SimWorldParts {
    /// Its dynamics.
    pub model: Box<dyn WorldModel>,
    /// Its initial state.
    pub world: World,
    /// Where the world thread publishes snapshots (the sim cameras read them).
    pub publisher: WorldPublisher,
    /// The simulated hand (the planner's gripper is a clone of it).
    pub gripper: SharedSimGripper,
}

/// The vision stages' parts: cameras, detector, localizer, trackers.
pub struct VisionParts {
    /// The top camera first, then the side camera, then any further cameras.
    pub cameras: Vec<CameraSource>,
    /// The detector.
    pub detector: Box<dyn Detector>,
    /// The two-camera localizer.
    pub localizer: Localizer,
    /// The trackers, one per class.
    pub trackers: ClassTrackers,
}

/// Everything a pipeline runs; `crate::assembly::parts` builds it from the configuration and
/// tests replace single parts (a failing camera, a failing detector, a faulty driver).
pub struct PipelineParts {
    /// Capture, detection, localization and tracking; `None` = no cameras configured
    /// (the planner never gets an object).
    pub vision: Option<VisionParts>,
    /// The robot model of the control loop.
    pub model: PandaModel,
    /// The robot.
    pub driver: Box<dyn RobotDriver>,
    /// The hand.
    pub gripper: Box<dyn Gripper>,
    /// The task planner.
    pub planner: Box<dyn TaskPlanner>,
    /// The simulated world, when the robot or the cameras are simulated.
    pub world: Option<SimWorldParts>,
}

/// The sections of the file the pipeline itself reads (`config::Config::pipeline_settings`
/// builds it): its rates and queues, the stages' thread placement, the control loop's and
/// the robot's sections.
#[derive(Debug, Clone, Copy)]
pub struct PipelineSettings<'a> {
    /// `[pipeline]`.
    pub pipeline: &'a PipelineConfig,
    /// `[threads]`.
    pub threads: &'a ThreadsConfig,
    /// `[control]`.
    pub control: &'a ControlConfig,
    /// `[robot]`.
    pub robot: &'a RobotConfig,
}

/// How the pipeline ended.
#[derive(Debug, Clone)]
pub struct PipelineEnd {
    /// Why the control loop returned; `None` when its thread panicked.
    pub loop_end: Option<LoopEnd>,
    /// The loop's final statistics.
    pub loop_stats: LoopStats,
    /// The counters and events at the end.
    pub snapshot: PipelineSnapshot,
    /// Stage threads that panicked.
    pub panicked: Vec<String>,
}

/// The running pipeline.
pub struct Pipeline {
    shared: Arc<Shared>,
    planner_stop: Arc<AtomicBool>,
    loop_stop: Arc<AtomicBool>,
    stage_stop: Arc<AtomicBool>,
    planner: Option<JoinHandle<PlannerEnd>>,
    planner_end: Option<PlannerEnd>,
    control: Option<JoinHandle<(LoopEnd, LoopStats)>>,
    stages: Vec<(String, JoinHandle<()>)>,
    realtime: RealtimeReport,
    panicked: Vec<String>,
    operator: Operator,
}

fn spawn_err(stage: &str) -> impl FnOnce(std::io::Error) -> PipelineError + '_ {
    move |source| PipelineError::Spawn {
        stage: stage.to_string(),
        source,
    }
}

fn tcp_of(stats: &LoopStats) -> Option<Isometry3<f64>> {
    if stats.ticks == 0 {
        return None;
    }
    Some(stats.isometry())
}

fn run_world(mut parts: SimWorldParts, rate_hz: f64, shared: Arc<Shared>, stop: Arc<AtomicBool>) {
    let period = (1e9 / rate_hz.clamp(1.0, 1000.0)) as u64;
    let mut next = clock::now_ns();
    let mut last = next as f64 * 1e-9;
    while !stop.load(Ordering::Relaxed) {
        next += period;
        let now = clock::now_ns();
        if next < now {
            next = now;
        }
        clock::sleep_until_ns(next, 0);
        let t = clock::now_ns() as f64 * 1e-9;
        let hand = HandView {
            tcp: tcp_of(&shared.loop_stats()),
        };
        let (model, world) = (&mut parts.model, &mut parts.world);
        parts
            .gripper
            .with(|g| model.step(t, t - last, &hand, g, world));
        last = t;
        parts.publisher.publish(t, parts.world.clone());
    }
}

impl Pipeline {
    /// Starts every stage (see the module doc for the order).
    pub fn start(
        config: PipelineSettings<'_>,
        parts: PipelineParts,
    ) -> Result<Self, PipelineError> {
        Self::start_tapped(config, parts, TapSenders::off())
    }

    /// [`start`](Self::start), the stages offering their data to `taps` (a recorder's:
    /// [`super::tap::taps`]).
    pub fn start_tapped(
        config: PipelineSettings<'_>,
        parts: PipelineParts,
        taps: TapSenders,
    ) -> Result<Self, PipelineError> {
        let TapSenders {
            vision: vision_tap,
            tracks: track_tap,
            planner: planner_tap,
        } = taps;
        let (p, threads) = (config.pipeline, config.threads);
        let PipelineParts {
            vision,
            model,
            driver,
            gripper,
            planner,
            world,
        } = parts;
        let names: Vec<String> = match &vision {
            Some(v) if v.cameras.len() < 2 => {
                return Err(PipelineError::Unsupported {
                    key: "cameras",
                    value: format!("{} entries", v.cameras.len()),
                    why: "the pipeline localizes with at least two cameras (first = top, second = side)"
                        .into(),
                });
            }
            Some(v) => v
                .cameras
                .iter()
                .map(|c| c.camera.name().to_string())
                .collect(),
            None => Vec::new(),
        };
        let shared = Arc::new(Shared::new(&names, clock::now_ns()));
        let (operator, operator_rx) = operator_channel();
        let planner_stop = Arc::new(AtomicBool::new(false));
        let loop_stop = Arc::new(AtomicBool::new(false));
        let stage_stop = Arc::new(AtomicBool::new(false));

        // 1. The control loop, real-time, holding the arm where it is.
        let (mut control, link) = ControlLoop::new(config.control, config.robot, model, driver)?;
        let (report_tx, report_rx) = crossbeam_channel::bounded(1);
        let stop = Arc::clone(&loop_stop);
        let control_handle = spawn_control(&config.control.realtime, move |setup| {
            let ok = setup.is_ok();
            let _ = report_tx.send(setup);
            if !ok {
                return (LoopEnd::TickLimit, *control.stats());
            }
            let end = control.run_supervised(&stop);
            (end, *control.stats())
        })
        .map_err(spawn_err("control"))?;
        let realtime = match report_rx.recv_timeout(Duration::from_secs(5)) {
            Ok(Ok(report)) => report,
            Ok(Err(e)) => {
                let _ = control_handle.join();
                return Err(e.into());
            }
            Err(_) => {
                loop_stop.store(true, Ordering::Relaxed);
                return Err(PipelineError::ControlStart);
            }
        };
        for w in &realtime.warnings {
            tracing::warn!(
                "control thread: {w}; continuing without it (control.realtime.require_realtime = false)"
            );
        }
        let mut pipeline = Pipeline {
            shared: Arc::clone(&shared),
            planner_stop: Arc::clone(&planner_stop),
            loop_stop,
            stage_stop: Arc::clone(&stage_stop),
            planner: None,
            planner_end: None,
            control: Some(control_handle),
            stages: Vec::new(),
            realtime,
            panicked: Vec::new(),
            operator,
        };
        // From here on an error drops `pipeline`, which stops what was started.

        // 2. The simulated world.
        if let Some(world) = world {
            let (s, st, rate) = (
                Arc::clone(&shared),
                Arc::clone(&stage_stop),
                p.world_rate_hz,
            );
            let h = spawn_stage("sim-world", threads.world, move || {
                run_world(world, rate, s, st);
            })
            .map_err(spawn_err("world"))?;
            pipeline.stages.push(("world".into(), h));
        }

        // 3–5. Capture (one thread per camera), inference, estimation.
        let (track_w, track_r) = handoff(None);
        match vision {
            Some(v) => pipeline.start_vision(config, v, track_w, vision_tap, track_tap)?,
            None => tracing::warn!(
                "no [[cameras]] configured: running without vision (the planner gets no object)"
            ),
        }

        // 6. The planner.
        let stage = PlannerStage {
            planner,
            link,
            gripper,
            tracks: track_r,
            rate_hz: p.planner_rate_hz,
            stale_after_s: p.stale_after_s,
            operator: Some(operator_rx),
            tap: planner_tap,
        };
        let s = Arc::clone(&shared);
        let h = spawn_stage("planner", threads.planner, move || {
            stage.run(s, planner_stop)
        })
        .map_err(spawn_err("planner"))?;
        pipeline.planner = Some(h);
        Ok(pipeline)
    }

    fn start_vision(
        &mut self,
        config: PipelineSettings<'_>,
        vision: VisionParts,
        track_w: HandoffWriter<Option<ObjectTrack>>,
        vision_tap: VisionTap,
        track_tap: TrackTap,
    ) -> Result<(), PipelineError> {
        let (p, threads) = (config.pipeline, config.threads);
        let shared = Arc::clone(&self.shared);
        let stage_stop = Arc::clone(&self.stage_stop);
        let VisionParts {
            cameras,
            detector,
            localizer,
            trackers,
        } = vision;
        let names: Vec<String> = shared.cameras.iter().map(|c| c.name.clone()).collect();
        let mut receivers = Vec::new();
        for (index, source) in cameras.into_iter().enumerate() {
            let (tx, rx) = drop_oldest(p.frame_queue);
            receivers.push(rx);
            let (s, st) = (Arc::clone(&shared), Arc::clone(&stage_stop));
            let name = format!("capture-{}", names[index]);
            let h = spawn_stage(&name, threads.capture, move || {
                run_capture(index, source, tx, s, st);
            })
            .map_err(spawn_err(&name))?;
            self.stages.push((name, h));
        }

        // 4. Inference.
        let (batch_tx, batch_rx) = drop_oldest(p.detection_queue);
        let mut allowed = [false; 3];
        for c in crate::object::ObjectClass::ALL {
            allowed[c.index()] =
                p.target_classes.is_empty() || p.target_classes.iter().any(|t| t == c.name());
        }
        let inference = InferenceStage {
            frames: receivers,
            detector,
            localizer,
            allowed,
            pair_tolerance_s: p.pair_tolerance_s,
            camera_timeout_s: p.camera_timeout_s,
            out: batch_tx,
            tap: vision_tap,
        };
        let (s, st) = (Arc::clone(&shared), Arc::clone(&stage_stop));
        let h = spawn_stage("inference", threads.inference, move || inference.run(s, st))
            .map_err(spawn_err("inference"))?;
        self.stages.push(("inference".into(), h));

        // 5. Estimation.
        let (s, st, stale) = (
            Arc::clone(&shared),
            Arc::clone(&stage_stop),
            p.stale_after_s,
        );
        let h = spawn_stage("estimation", threads.estimation, move || {
            run_estimation(trackers, batch_rx, track_w, stale, s, st, track_tap);
        })
        .map_err(spawn_err("estimation"))?;
        self.stages.push(("estimation".into(), h));

        Ok(())
    }

    /// What the control thread's real-time setup achieved.
    pub fn realtime_report(&self) -> &RealtimeReport {
        &self.realtime
    }

    /// Where a person's requests go (`graspd ctl`, [`super::operator`]).
    pub fn operator(&self) -> Operator {
        self.operator.clone()
    }

    /// The counters, events and loop statistics the stages share (reporting threads and the
    /// recorder sample them).
    pub fn shared(&self) -> Arc<Shared> {
        Arc::clone(&self.shared)
    }

    /// The counters and events now.
    pub fn snapshot(&self) -> PipelineSnapshot {
        self.shared.snapshot()
    }

    /// The loop's newest statistics.
    pub fn loop_stats(&mut self) -> LoopStats {
        match self.planner_end.as_mut() {
            Some(end) => end.link.stats(),
            None => self.shared.loop_stats(),
        }
    }

    /// Whether the control thread has ended (after a stop, or on its own after a
    /// persistent driver failure).
    pub fn is_control_finished(&self) -> bool {
        self.control.as_ref().is_none_or(|h| h.is_finished())
    }

    /// The first stage thread (planner included) that ended while the pipeline was meant
    /// to run; such an end is a fault (a panic).
    pub fn ended_stage(&self) -> Option<String> {
        if self.planner_stop.load(Ordering::Relaxed) {
            return None;
        }
        if self.planner.as_ref().is_some_and(|h| h.is_finished()) {
            return Some("planner".into());
        }
        self.stages
            .iter()
            .find(|(_, h)| h.is_finished())
            .map(|(n, _)| n.clone())
    }

    /// Stops the planner (waiting for it) and asks the loop to bring the arm to rest.
    /// The other stages keep running until [`finish`](Self::finish).
    pub fn request_stop(&mut self, why: &str) {
        if self.planner_stop.swap(true, Ordering::Relaxed) {
            return;
        }
        self.shared.event(
            "pipeline",
            EventKind::Stopping,
            format!("stopping ({why}): planner first, then the arm comes to rest"),
        );
        if let Some(h) = self.planner.take() {
            match h.join() {
                Ok(end) => self.planner_end = Some(end),
                Err(_) => self.panicked.push("planner".into()),
            }
        }
        self.loop_stop.store(true, Ordering::Relaxed);
    }

    /// Stops everything in order and waits for every thread.
    pub fn finish(mut self) -> PipelineEnd {
        self.request_stop("finish");
        let (loop_end, mut loop_stats) = match self.control.take().map(JoinHandle::join) {
            Some(Ok((end, stats))) => (Some(end), stats),
            Some(Err(_)) => {
                self.panicked.push("control".into());
                (None, self.shared.loop_stats())
            }
            None => (None, self.shared.loop_stats()),
        };
        if let Some(end) = self.planner_end.as_mut() {
            let newest = end.link.stats();
            if newest.ticks >= loop_stats.ticks {
                loop_stats = newest;
            }
        }
        self.shared.set_loop_stats(loop_stats);
        self.stage_stop.store(true, Ordering::Relaxed);
        for (name, h) in std::mem::take(&mut self.stages) {
            if h.join().is_err() {
                self.panicked.push(name);
            }
        }
        PipelineEnd {
            loop_end,
            loop_stats,
            snapshot: self.shared.snapshot(),
            panicked: std::mem::take(&mut self.panicked),
        }
    }
}

impl Drop for Pipeline {
    /// A pipeline dropped without [`finish`](Pipeline::finish) still stops its threads:
    /// the loop brings the arm to rest, the other stages end on their own.
    fn drop(&mut self) {
        self.planner_stop.store(true, Ordering::Relaxed);
        self.loop_stop.store(true, Ordering::Relaxed);
        self.stage_stop.store(true, Ordering::Relaxed);
    }
}
