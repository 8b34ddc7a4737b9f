//! Test support for the pipeline tests: a deliberately naive approach planner, and
//! wrappers that make a camera, the detector, the world or the robot driver fail on
//! demand. None of this is product code.

#![allow(dead_code)] // each test file uses a different subset

use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use graspd::assembly;
use graspd::config::Config;
use graspd::control::{CartesianTarget, ControlCommand};
use graspd::gripper::SimGripper;
use graspd::model::{JointVector, PandaModel};
use graspd::pipeline::{Pipeline, PipelineParts, PipelineSnapshot};
use graspd::plan::task::{PlannerAction, PlannerInput, TaskPlanner, TaskStatus};
use graspd::robot::{DriverError, Pacing, RobotDriver, RobotState, SimRobot, SimRobotOptions};
use graspd::sim::world::World;
use graspd::sim::world_thread::{HandView, StaticWorld, WorldModel};
use graspd::vision::capture::{Camera, CameraError};
use graspd::vision::detect::DetectorStats;
use graspd::vision::frame::ImageFrame;
use graspd::vision::{DetectError, Detection, Detector};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Height of the approach point above the object (m).
pub const ABOVE_M: f64 = 0.15;

/// What the approach planner saw and did.
#[derive(Debug, Default, Clone)]
pub struct ApproachRecord {
    /// Steps taken.
    pub steps: u64,
    /// Steps with an object in the input.
    pub seen: u64,
    /// Steps without an object after one had been seen.
    pub unseen_after_seen: u64,
    /// The approach point (object + 15 cm up), once an object was seen.
    pub goal: Option<Vector3<f64>>,
    /// Where the arm was when the approach began.
    pub start: Option<Vector3<f64>>,
    /// Distance the commanded target has travelled (m).
    pub progress_m: f64,
    /// Commands sent.
    pub commands: u64,
}

/// A deliberately naive planner (test support): once it has seen an object it creeps its
/// `Track` target at `speed` toward a point 15 cm above it, and keeps doing so even when
/// the object is no longer handed to it, so that the pipeline's stale-target guard is
/// what keeps the arm from moving toward a stale target.
pub struct ApproachPlanner {
    /// Shared with the test.
    pub record: Arc<Mutex<ApproachRecord>>,
    speed: f64,
    target: Option<Vector3<f64>>,
    orientation: Option<UnitQuaternion<f64>>,
    last_now: Option<f64>,
}

impl ApproachPlanner {
    /// A planner creeping at `speed` (m/s) and its record.
    pub fn new(speed: f64) -> (Self, Arc<Mutex<ApproachRecord>>) {
        let record = Arc::new(Mutex::new(ApproachRecord::default()));
        (
            ApproachPlanner {
                record: Arc::clone(&record),
                speed,
                target: None,
                orientation: None,
                last_now: None,
            },
            record,
        )
    }
}

impl TaskPlanner for ApproachPlanner {
    fn step(&mut self, input: &PlannerInput, actions: &mut Vec<PlannerAction>) -> TaskStatus {
        let mut rec = self.record.lock().expect("record");
        rec.steps += 1;
        let dt = self.last_now.map_or(0.0, |t| (input.now_s - t).max(0.0));
        self.last_now = Some(input.now_s);
        match input.object {
            Some(o) => {
                rec.seen += 1;
                rec.goal = Some(o.position + Vector3::new(0.0, 0.0, ABOVE_M));
            }
            None if rec.goal.is_some() => rec.unseen_after_seen += 1,
            None => {}
        }
        let Some(goal) = rec.goal else {
            return TaskStatus::Waiting;
        };
        let arm = Vector3::from(input.loop_stats.position);
        let [x, y, z, w] = input.loop_stats.orientation;
        let orientation = *self
            .orientation
            .get_or_insert_with(|| UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)));
        let start = *rec.start.get_or_insert(arm);
        let target = self.target.get_or_insert(arm);
        let to_goal = goal - *target;
        let step = (self.speed * dt).min(to_goal.norm());
        if let Some(dir) = to_goal.try_normalize(1e-9) {
            *target += dir * step;
        }
        rec.progress_m = (*target - start).norm();
        rec.commands += 1;
        actions.push(PlannerAction::Control(ControlCommand::Track(
            CartesianTarget {
                position: *target,
                orientation,
                gains: None,
            },
        )));
        if (arm - goal).norm() < 0.01 {
            TaskStatus::Done
        } else {
            TaskStatus::Running("approach")
        }
    }
}

/// A camera that delivers `budget` more frames, then fails with a broken stream
/// (`budget` < 0: unlimited). The test sets the budget when it wants the failure.
pub struct FailAfter {
    inner: Box<dyn Camera>,
    budget: Arc<AtomicI64>,
}

impl FailAfter {
    /// Wraps `inner`; the returned counter is the remaining frames (−1 = unlimited).
    pub fn new(inner: Box<dyn Camera>) -> (Self, Arc<AtomicI64>) {
        let budget = Arc::new(AtomicI64::new(-1));
        (
            FailAfter {
                inner,
                budget: Arc::clone(&budget),
            },
            budget,
        )
    }
}

impl Camera for FailAfter {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn grab(&mut self) -> Result<ImageFrame, CameraError> {
        let left = self.budget.load(Ordering::Relaxed);
        if left == 0 {
            // A dead USB camera: the read times out.
            std::thread::sleep(Duration::from_millis(30));
            return Err(CameraError::Disconnected {
                camera: self.inner.name().to_string(),
                device: "test camera".into(),
                why: "test: the camera stopped delivering frames".into(),
            });
        }
        if left > 0 {
            self.budget.fetch_sub(1, Ordering::Relaxed);
        }
        self.inner.grab()
    }
}

/// A detector that fails on every frame once `fail` is set.
pub struct FailingDetector {
    inner: Box<dyn Detector>,
    fail: Arc<AtomicBool>,
}

impl FailingDetector {
    /// Wraps `inner`; set the flag to make it fail.
    pub fn new(inner: Box<dyn Detector>) -> (Self, Arc<AtomicBool>) {
        let fail = Arc::new(AtomicBool::new(false));
        (
            FailingDetector {
                inner,
                fail: Arc::clone(&fail),
            },
            fail,
        )
    }
}

impl Detector for FailingDetector {
    fn detect(&mut self, frame: &ImageFrame) -> Result<Vec<Detection>, DetectError> {
        if self.fail.load(Ordering::Relaxed) {
            return Err(DetectError::Inference {
                path: "test model".into(),
                why: "test: the detector errors".into(),
            });
        }
        self.inner.detect(frame)
    }
    fn stats(&self) -> DetectorStats {
        self.inner.stats()
    }
    fn class_names(&self) -> &[String] {
        self.inner.class_names()
    }
}

/// A static world whose objects vanish when `gone` is set (nothing left to detect).
pub struct VanishingWorld {
    gone: Arc<AtomicBool>,
}

impl VanishingWorld {
    /// The world and its switch.
    pub fn new() -> (Self, Arc<AtomicBool>) {
        let gone = Arc::new(AtomicBool::new(false));
        (
            VanishingWorld {
                gone: Arc::clone(&gone),
            },
            gone,
        )
    }
}

impl WorldModel for VanishingWorld {
    fn step(
        &mut self,
        t: f64,
        dt: f64,
        hand: &HandView,
        gripper: &mut SimGripper,
        world: &mut World,
    ) {
        StaticWorld.step(t, dt, hand, gripper, world);
        if self.gone.load(Ordering::Relaxed) {
            world.objects.clear();
        }
    }
}

/// Switches of a [`FaultyDriver`].
#[derive(Default)]
pub struct DriverFaults {
    /// The next `read_state` fails once.
    pub error_once: AtomicBool,
    /// `read_state` stalls for `stall` this many more times.
    pub stalls_left: AtomicU64,
}

/// A driver that fails or stalls on demand.
pub struct FaultyDriver<D> {
    inner: D,
    faults: Arc<DriverFaults>,
    stall: Duration,
    tick: u64,
}

impl<D: RobotDriver> RobotDriver for FaultyDriver<D> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn pacing(&self) -> Pacing {
        self.inner.pacing()
    }
    fn read_state(&mut self) -> Result<RobotState, DriverError> {
        self.tick += 1;
        if self.faults.error_once.swap(false, Ordering::Relaxed) {
            return Err(DriverError::Injected { tick: self.tick });
        }
        if self.faults.stalls_left.load(Ordering::Relaxed) > 0 {
            self.faults.stalls_left.fetch_sub(1, Ordering::Relaxed);
            std::thread::sleep(self.stall);
        }
        self.inner.read_state()
    }
    fn send_torque(&mut self, tau: &JointVector) -> Result<(), DriverError> {
        self.inner.send_torque(tau)
    }
}

/// The sim config for pipeline tests: HSV detector, Kalman filter (fast to build), a 1 s
/// staleness limit. Debug builds cannot run the 1 kHz loop's model in 1 ms nor render
/// 640×480 at 30 FPS, so there the cameras are rendered at a quarter of the size and late
/// ticks are tolerated; `scripts/test.sh` runs the suite in release with the shipped limits.
pub fn test_config() -> Config {
    let mut c = Config::embedded_sim().expect("embedded sim config");
    // The demo scene standing still (the tests bring their own planner).
    c.pipeline.planner = graspd::pipeline::config::PlannerKind::Idle;
    c.detector.backend = graspd::vision::config::DetectorBackend::Hsv;
    c.tracking.filter = graspd::estimate::FilterKind::Kf;
    // 1 s, not the shipped 0.5 s: on a loaded 2-core machine frames can arrive several
    // hundred ms late (seen: a no-fault run declared stale at 0.3 s beside a parallel
    // `graspd run`); these tests check what happens once an estimate is stale, not how soon.
    c.pipeline.stale_after_s = 1.0;
    // The VM stalls for a few ms now and then; only the deadline test wants the shipped limit.
    c.control.safety.max_consecutive_misses = 50;
    if cfg!(debug_assertions) {
        // Every tick of a debug build is late (its model terms take ~1.4 ms).
        c.control.safety.max_consecutive_misses = u32::MAX;
        c.capture.fps = 15.0;
        c.pipeline.stale_after_s = 0.6;
        c.pipeline.pair_tolerance_s = 0.05;
        for cam in &mut c.cameras {
            cam.width /= 4;
            cam.height /= 4;
            cam.fx /= 4.0;
            cam.fy /= 4.0;
            cam.cx /= 4.0;
            cam.cy /= 4.0;
        }
        for h in &mut c.detector.hsv {
            h.min_area_px = (h.min_area_px / 16).max(2);
        }
    }
    c
}

/// The parts for `config` around a simulated robot behind a [`FaultyDriver`].
pub fn sim_parts(
    config: &Config,
    planner: Box<dyn TaskPlanner>,
) -> (PipelineParts, Arc<DriverFaults>) {
    let model = PandaModel::embedded().expect("embedded model");
    let mut options =
        SimRobotOptions::from_config(&config.sim, JointVector::from(config.robot.home_q));
    options.pacing = Pacing::Host;
    let faults = Arc::new(DriverFaults::default());
    let driver = FaultyDriver {
        inner: SimRobot::new(model.clone(), options),
        faults: Arc::clone(&faults),
        stall: Duration::from_millis(150),
        tick: 0,
    };
    let (parts, _notes) = assembly::parts_from_config(config, model, Box::new(driver), planner)
        .expect("parts from the sim config");
    (parts, faults)
}

/// Waits until `cond` holds on a snapshot (polling every 20 ms), at most `timeout`.
pub fn wait_for(
    pipeline: &Pipeline,
    timeout: Duration,
    what: &str,
    mut cond: impl FnMut(&PipelineSnapshot) -> bool,
) -> PipelineSnapshot {
    let started = Instant::now();
    loop {
        let s = pipeline.snapshot();
        if cond(&s) {
            return s;
        }
        assert!(
            started.elapsed() < timeout,
            "timed out after {timeout:?} waiting for {what}; last status: {}\nevents: {:#?}",
            s.status_line(None),
            s.events
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Largest joint speed (rad/s) in a snapshot's loop state.
pub fn max_joint_speed(s: &PipelineSnapshot) -> f64 {
    s.loop_stats.dq.iter().fold(0.0, |m, v| m.max(v.abs()))
}
