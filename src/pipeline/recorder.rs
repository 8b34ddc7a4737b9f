//! The recorder thread of `graspd run --record FILE`: drains the stages' taps
//! ([`super::tap`]: the loop's statistics come with the planner's samples), collects the
//! pipeline's events from [`Shared`], and writes everything into an MCAP file ([`crate::record`]; the topics and
//! rates are tabled there). It is an ordinary thread placed beside the other non-real-time
//! stages; the 1 kHz loop does no I/O for it.
//!
//! Times: every message is logged at its own time on the host's monotonic clock (capture
//! time for images, boxes and tracks; the planner's sampling time for the arm) shifted to UNIX time by
//! the offset between the two clocks at start, so a viewer shows wall-clock times.
//!
//! The covariance ellipsoids of `/scene/objects` are 3 standard deviations of each
//! tracker's own position covariance (`Tracker::position_covariance`: the particle
//! filter's weighted particle spread, the Kalman filters' `P`, the linear fit's residual
//! variance). The window filters (FIR, average, median) have none: theirs are 3 standard
//! deviations of their innovations (running mean of their squares per axis, weight
//! [`INNOVATION_WEIGHT`]), marked `covariance_source: innovations`.

use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use nalgebra::{Matrix3, Vector3};

use super::config::ThreadPlacement;
use super::status::Shared;
use super::tap::{Decimator, PlannedPath, PlannerSample, TapReceivers, TrackSample, VisionSample};
use super::threads::spawn_stage;
use crate::control::clock;
use crate::model::PandaModel;
use crate::record::{self, McapError, ObjectView, SetpointTrail, TopicWriter};
use crate::vision::config::CameraConfig;

/// Weight of a new innovation in the running mean of squares (per axis).
pub const INNOVATION_WEIGHT: f64 = 0.1;
/// How often the pipeline's events are collected (Hz).
const EVENTS_HZ: f64 = 5.0;
/// The thread's pause between rounds (ns): the taps buffer meanwhile.
const POLL_NS: u64 = 10_000_000;

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The file could not be created.
    #[error("cannot create the recording {path}: {source}")]
    Create {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Writing failed (disk full, …); the recording ends there.
    #[error("writing the recording {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: McapError,
    },
    /// The thread could not be started.
    #[error("cannot start the recorder thread: {0}")]
    Spawn(std::io::Error),
    /// The live viewer's address cannot be listened on.
    #[error("--viewer {addr}: cannot listen there: {source}")]
    Viewer {
        /// The address.
        addr: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The thread panicked.
    #[error("the recorder thread panicked; the recording may be cut off")]
    Panicked,
}

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordEnd {
    /// The file (none when only the live view ran).
    pub path: Option<PathBuf>,
    /// Messages written.
    pub messages: u64,
}

/// The running recorder.
pub struct Recorder {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Result<RecordEnd, RecordError>>,
}

/// What the recorder needs besides the taps.
pub struct RecorderInputs {
    /// The cameras (`[[cameras]]`: poses and intrinsics for frames, frustums, calibrations).
    pub cameras: Vec<CameraConfig>,
    /// The arm's model (link frames from the joint angles).
    pub model: PandaModel,
    /// Where the thread runs (no real-time priority).
    pub placement: ThreadPlacement,
}

impl Recorder {
    /// Creates `path` (a recording) and/or listens on `viewer` (the live view,
    /// [`record::live`]) and starts the thread.
    pub fn start(
        path: Option<&Path>,
        viewer: Option<&str>,
        inputs: RecorderInputs,
        shared: Arc<Shared>,
        taps: TapReceivers,
    ) -> Result<Self, RecordError> {
        let file = path
            .map(|p| {
                std::fs::File::create(p).map_err(|source| RecordError::Create {
                    path: p.to_path_buf(),
                    source,
                })
            })
            .transpose()?;
        let live = viewer
            .map(|addr| {
                record::live::LiveServer::bind(addr).map_err(|source| RecordError::Viewer {
                    addr: addr.to_string(),
                    source,
                })
            })
            .transpose()?;
        if let Some(l) = &live {
            tracing::info!(
                "live view on ws://{} (Foxglove: Open connection → Foxglove WebSocket)",
                l.local_addr()
            );
        }
        let path = path.map(Path::to_path_buf);
        let shown = path
            .as_ref()
            .map_or_else(|| "the live view".to_string(), |p| p.display().to_string());
        let writer =
            TopicWriter::with_outputs(file.map(BufWriter::new), live).map_err(|source| {
                RecordError::Write {
                    path: PathBuf::from(&shown),
                    source,
                }
            })?;
        let stop = Arc::new(AtomicBool::new(false));
        let st = Arc::clone(&stop);
        let placement = ThreadPlacement {
            priority: None,
            ..inputs.placement
        };
        let handle = spawn_stage("recorder", placement, move || {
            let mut sampler = Sampler::new(writer, inputs, shared);
            let result = sampler.run(&taps, &st).and_then(|()| sampler.finish());
            result
                .map(|messages| RecordEnd {
                    path: path.clone(),
                    messages,
                })
                .map_err(|source| {
                    tracing::error!("recording {shown}: {source}; the rest is not recorded");
                    RecordError::Write {
                        path: PathBuf::from(shown),
                        source,
                    }
                })
        })
        .map_err(RecordError::Spawn)?;
        Ok(Recorder { stop, handle })
    }

    /// Drains what is left, writes the summary and closes the file.
    pub fn finish(self) -> Result<RecordEnd, RecordError> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().map_err(|_| RecordError::Panicked)?
    }
}

struct Sampler<W: std::io::Write> {
    out: TopicWriter<W>,
    cameras: Vec<CameraConfig>,
    model: PandaModel,
    shared: Arc<Shared>,
    /// UNIX ns − monotonic ns.
    offset_ns: i128,
    frames: Decimator,
    gripper: Decimator,
    loop_stats: Decimator,
    fixed: Decimator,
    plan: Decimator,
    events: Decimator,
    events_seen: u64,
    trail: SetpointTrail,
    path: PlannedPath,
    meeting: Option<Vector3<f64>>,
    variance: [Option<[f64; 3]>; 3],
}

impl<W: std::io::Write> Sampler<W> {
    fn new(out: TopicWriter<W>, inputs: RecorderInputs, shared: Arc<Shared>) -> Self {
        let now = clock::now_ns();
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i128);
        Sampler {
            out,
            cameras: inputs.cameras,
            model: inputs.model,
            shared,
            offset_ns: unix - now as i128,
            frames: Decimator::new(record::ARM_FRAMES_HZ),
            gripper: Decimator::new(record::GRIPPER_HZ),
            loop_stats: Decimator::new(record::LOOP_STATS_HZ),
            fixed: Decimator::new(record::STATIC_HZ),
            plan: Decimator::new(record::PLAN_HZ),
            events: Decimator::new(EVENTS_HZ),
            events_seen: 0,
            trail: SetpointTrail::default(),
            path: PlannedPath::none(),
            meeting: None,
            variance: [None; 3],
        }
    }

    fn unix(&self, mono_ns: u64) -> u64 {
        (mono_ns as i128 + self.offset_ns).max(0) as u64
    }

    fn unix_s(&self, mono_s: f64) -> u64 {
        self.unix((mono_s.max(0.0) * 1e9) as u64)
    }

    fn run(&mut self, taps: &TapReceivers, stop: &AtomicBool) -> Result<(), McapError> {
        loop {
            let stopping = stop.load(Ordering::Relaxed);
            if !self.out.is_listened() {
                // Live view only and no viewer connected: nothing to encode for.
                let _ = (
                    taps.vision.try_iter().count(),
                    taps.tracks.try_iter().count(),
                );
                let _ = (
                    taps.planner.try_iter().count(),
                    taps.paths.try_iter().count(),
                );
                if stopping {
                    return Ok(());
                }
                clock::sleep_until_ns(clock::now_ns() + POLL_NS, 0);
                continue;
            }
            for v in taps.vision.try_iter() {
                self.vision(&v)?;
            }
            for t in taps.tracks.try_iter() {
                self.tracks(&t)?;
            }
            for p in taps.paths.try_iter() {
                self.path = p.path;
            }
            for p in taps.planner.try_iter() {
                self.planner(&p)?;
            }
            let now = clock::now_ns();
            self.sample(now, stopping)?;
            if stopping {
                return Ok(());
            }
            clock::sleep_until_ns(now + POLL_NS, 0);
        }
    }

    fn finish(self) -> Result<u64, McapError> {
        let n = self.out.message_count();
        self.out.finish()?;
        Ok(n)
    }

    fn vision(&mut self, v: &VisionSample) -> Result<(), McapError> {
        for c in &v.cameras {
            let ns = self.unix_s(c.t);
            if let Some(frame) = &c.image {
                self.out.image(ns, frame)?;
            }
            self.out.detections(ns, &c.camera, &c.detections)?;
        }
        Ok(())
    }

    fn tracks(&mut self, t: &TrackSample) -> Result<(), McapError> {
        let ns = self.unix_s(t.t);
        for (class, d) in &t.innovations {
            let squares = [d.x * d.x, d.y * d.y, d.z * d.z];
            let slot = &mut self.variance[class.index()];
            *slot = Some(match slot {
                None => squares,
                Some(v) => std::array::from_fn(|k| {
                    (1.0 - INNOVATION_WEIGHT) * v[k] + INNOVATION_WEIGHT * squares[k]
                }),
            });
            self.out.innovation(ns, *class, d)?;
        }
        let views: Vec<ObjectView> = t
            .tracks
            .iter()
            .map(|v| ObjectView {
                class: v.class,
                position: v.position,
                velocity: v.velocity,
                predicted: v.predicted,
                covariance: v.covariance.or_else(|| {
                    self.variance[v.class.index()].map(|d| Matrix3::from_diagonal(&d.into()))
                }),
                covariance_source: if v.covariance.is_some() {
                    "tracker"
                } else {
                    "innovations"
                },
                target: t.target == Some(v.class),
                truth: None,
            })
            .collect();
        self.out.objects(ns, &views)
    }

    /// The arm (every sample: [`record::ARM_STATE_HZ`]), its frames, the hand, the loop's
    /// statistics and the plan, each at its rate of sample time.
    fn planner(&mut self, p: &PlannerSample) -> Result<(), McapError> {
        let ns = self.unix_s(p.t);
        let stats = &p.loop_stats;
        self.meeting = p.meeting_point;
        self.out.arm_state(ns, stats)?;
        self.trail.push(p.t, Vector3::from(stats.target_position));
        if self.frames.due(p.t) {
            self.out.arm_frames(ns, stats, &self.model)?;
        }
        if self.gripper.due(p.t) {
            self.out.gripper(ns, &p.gripper)?;
        }
        if self.loop_stats.due(p.t) {
            self.out.loop_stats(ns, stats)?;
        }
        if self.plan.due(p.t) {
            self.out
                .plan(ns, self.meeting, &self.trail.points(), &self.path)?;
        }
        Ok(())
    }

    /// The cameras and the arm's shape ([`record::STATIC_HZ`]) and the new events.
    fn sample(&mut self, now: u64, stopping: bool) -> Result<(), McapError> {
        let ns = self.unix(now);
        let t = now as f64 * 1e-9;
        if self.fixed.due(t) {
            self.out.arm_scene(ns)?;
            self.out.cameras(ns, &self.cameras)?;
        }
        if self.events.due(t) || stopping {
            let snapshot = self.shared.snapshot();
            let first = snapshot.events_total - snapshot.events.len() as u64;
            for (k, e) in snapshot.events.iter().enumerate() {
                if first + k as u64 >= self.events_seen {
                    let t = self.unix_s(e.time_s);
                    self.out
                        .event(t, e.stage, &format!("{:?}", e.kind), &e.message)?;
                }
            }
            self.events_seen = snapshot.events_total;
        }
        Ok(())
    }
}
