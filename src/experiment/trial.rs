//! One simulated pick-and-place trial on the virtual clock: the sim robot and its
//! 1 kHz loop, the sim hand, the world (static object or belt), the batch camera
//! model, and the daemon's own stages — the estimation stage's trackers
//! ([`ClassTrackers`]: update, target selection) and the planner stage's step
//! ([`PlannerStep`]: the stale guard, the planner, the actions it lets through) — stepped
//! together every 1 ms in one thread, so a trial is deterministic for its seed.
//!
//! The world is contact physics (`crate::sim::physics`): the hand follows the measured
//! TCP, and the contact wrench on it reaches the arm as `τ_ext = Jᵀ w`.
//!
//! Success = the fingers held the object through lift and transport, and the released
//! object came to rest standing on the table within the place tolerance, with no
//! collision of the hand with the table or belt and no safety stop (SPEC §5, issue 12).

use std::sync::atomic::AtomicBool;

use nalgebra::{Isometry3, Translation3, Vector3};
use rand::SeedableRng;
use rand::rngs::SmallRng;
use serde::Serialize;

use crate::assembly::{self, SimArm};
use crate::config::Config;
use crate::control::stats::unit_quaternion_xyzw;
use crate::control::{ControlLoop, LoopLink, LoopMode, LoopStats, RestReason};
use crate::estimate::FilterKind;
use crate::experiment::failure::{FailureReason, TrialFacts, classify};
use crate::experiment::trace::TraceRow;
use crate::gripper::{Gripper, GripperState, SimGripper};
use crate::model::{JointVector, PandaModel};
use crate::object::ObjectClass;
use crate::pipeline::estimation::ClassTrackers;
use crate::pipeline::inference::{DetectionBatch, Measurement};
use crate::pipeline::planner::{PlannerStep, StepView};
use crate::plan::conveyor::ConveyorGrasp;
use crate::plan::pick_place::PickPlace;
use crate::plan::task::{ObjectTrack, TaskPlanner, TaskStatus};
use crate::robot::{Pacing, SimRobot};
use crate::sim::camera_model::{FrameScene, PerceptionModel, PerceptionStats};
use crate::sim::occlusion::{Capsule, panda_capsules, panda_render_parts};
use crate::sim::render::RenderOptions;
use crate::sim::world::{GraspOutcome, SimWorld, World, WorldFailure};
use crate::vision::Localizer;

/// Static objects on the table, or objects on the belt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Hash, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Scenario {
    /// Paper A: the object stands still on the table.
    Static,
    /// Paper B: the object moves on the conveyor belt.
    Conveyor,
}

impl Scenario {
    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Static => "static",
            Scenario::Conveyor => "conveyor",
        }
    }
}

/// Where a trial's boxes come from (`graspd sim --fidelity`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Hash, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Fidelity {
    /// The fitted camera model (`sim::camera_model`): fast.
    #[default]
    Model,
    /// Both cameras rendered each frame with the arm and hand, and the configured detector.
    Render,
}

impl Fidelity {
    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Fidelity::Model => "model",
            Fidelity::Render => "render",
        }
    }
}

/// What to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialSpec {
    /// The scenario.
    pub scenario: Scenario,
    /// The object.
    pub class: ObjectClass,
    /// Belt speed (m/s; 0 for static).
    pub speed: f64,
    /// Tracking filter.
    pub filter: FilterKind,
    /// Seed of everything random in the trial.
    pub seed: u64,
    /// Where the boxes come from (the world, the objects and the true cameras are the
    /// same for both).
    pub fidelity: Fidelity,
}

/// One sample of the end-effector profile (for plots like paper A Figs. 6–7).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProfileSample {
    /// Time (s).
    pub t: f64,
    /// TCP position (m), measured.
    pub position: [f64; 3],
    /// The planner's last commanded TCP position (m), once it commanded one.
    pub desired: Option<[f64; 3]>,
    /// TCP orientation (x, y, z, w).
    pub orientation: [f64; 4],
}

/// What a trial did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TrialResult {
    /// Grasped and placed, no safety stop.
    pub success: bool,
    /// The hand closed on the object.
    pub grasped: bool,
    /// Released within the place tolerance.
    pub placed: bool,
    /// Distance from the TCP to the object's centre when the hand finished closing (m).
    pub grasp_error_m: Option<f64>,
    /// The object's centre in the TCP frame when the hand finished closing (m).
    pub grasp_offset_m: Option<[f64; 3]>,
    /// Tracker prediction minus the true object centre when the hand finished closing (m).
    pub estimate_error_m: Option<[f64; 3]>,
    /// Distance of the TCP from the loop's commanded target when the hand finished closing (m).
    pub tracking_error_at_grasp_m: Option<f64>,
    /// Time from the start to the release (s).
    pub cycle_time_s: Option<f64>,
    /// Why the planner aborted, if it did.
    pub abort: Option<String>,
    /// Why the loop stopped the arm, if it did.
    pub safety_stop: Option<String>,
    /// Simulated time (s).
    pub sim_time_s: f64,
    /// Deadline misses (0 on the virtual clock unless compute overran).
    pub deadline_misses: u64,
    /// Streamed points the loop could not take directly (see `LoopStats::follow_filtered`).
    pub follow_filtered: u64,
    /// Why it failed (`None` when it succeeded; see `experiment::failure`).
    pub failure: Option<FailureReason>,
    /// The camera model's counters (frames, drops, occlusions, …).
    pub perception: PerceptionStats,
    /// The task steps with their start times (s), when the profile is recorded.
    #[serde(skip)]
    pub steps: Vec<(&'static str, f64)>,
    /// The end-effector profile every 10 ms, when asked for.
    #[serde(skip)]
    pub profile: Vec<ProfileSample>,
    /// One row per camera frame, when asked for (`graspd sim --trace`).
    #[serde(skip)]
    pub trace: Vec<TraceRow>,
}

/// What a trial records besides its result.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Recording {
    /// The end-effector profile every 10 ms.
    pub profile: bool,
    /// The per-frame trace.
    pub trace: bool,
}

/// Franka Hand stroke (m; datasheet: 80 mm): the trace's finger width at full opening.
const HAND_STROKE_M: f64 = 0.08;

/// What a trial shows an observer after every 1 ms tick (virtual time).
#[derive(Clone, Copy)]
pub struct TrialTick<'a> {
    /// Simulated time (s).
    pub now: f64,
    /// The loop's statistics after the tick.
    pub stats: &'a LoopStats,
    /// The hand.
    pub gripper: GripperState,
    /// The object's class and true position (m, base frame).
    pub object: (ObjectClass, Vector3<f64>),
    /// The tracker's newest track (its time is a capture time), if any.
    pub track: Option<ObjectTrack>,
    /// Whether the tracker took a new frame this tick.
    pub tracker_updated: bool,
    /// The task step.
    pub phase: &'static str,
    /// The planner's meeting point, while it has one.
    pub meeting_point: Option<Vector3<f64>>,
    /// The motion the planner streams.
    pub motion: Option<crate::plan::task::CurrentMotion<'a>>,
    /// The object class's tracker (for its covariance; query it only when
    /// `tracker_updated`).
    pub tracker: Option<&'a dyn crate::estimate::Tracker>,
}

/// Watches a trial tick by tick (`graspd sim --record` writes a recording from it); the
/// trial's outcome does not depend on it.
pub trait TrialObserver {
    /// Called after every tick.
    fn tick(&mut self, tick: &TrialTick<'_>);
}

/// No observer.
impl TrialObserver for () {
    fn tick(&mut self, _: &TrialTick<'_>) {}
}

/// Feeds the detections that arrived by `now` to the trackers (the estimation stage's
/// [`ClassTrackers::apply`], one batch a frame: a frame the object was not localized in is
/// a miss); true when any arrived.
fn perceive(
    now: f64,
    class: ObjectClass,
    perception: &mut PerceptionModel,
    scene: &FrameScene<'_>,
    trackers: &mut ClassTrackers,
    points: &mut Vec<Vector3<f64>>,
    arrived: &mut Vec<(f64, Option<crate::estimate::Observation>)>,
) -> bool {
    perception.step(now, scene, points, arrived);
    let changed = !arrived.is_empty();
    for (t, obs) in arrived.drain(..) {
        let measurements = obs
            .map(|o| Measurement {
                class,
                position: o.position,
            })
            .into_iter()
            .collect();
        trackers.apply(&DetectionBatch { t, measurements });
    }
    changed
}

/// The task step a planner status names.
fn phase_of(status: &TaskStatus) -> &'static str {
    match status {
        TaskStatus::Running(step) => step,
        TaskStatus::Waiting => "waiting",
        TaskStatus::Done => "done",
        TaskStatus::Aborted(_) => "aborted",
    }
}

/// Why a trial could not run at all (a configuration problem, not a failed grasp).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrialError {
    /// Planning setup failed.
    #[error(transparent)]
    Plan(#[from] crate::plan::moves::PlanError),
    /// Cameras for localization are missing or wrong.
    #[error(transparent)]
    Localize(#[from] crate::vision::LocalizeError),
    /// The loop could not start.
    #[error(transparent)]
    Loop(#[from] crate::control::LoopError),
    /// The contact physics could not start or failed.
    #[error(transparent)]
    Physics(#[from] crate::sim::physics::PhysicsError),
    /// `--fidelity render`: the configured detector could not start.
    #[error("the render fidelity runs the configured detector, which cannot start: {0}")]
    Detect(#[from] crate::vision::DetectError),
    /// A trial's trace could not be written.
    #[error("cannot write a trial's trace: {0}")]
    Trace(#[from] std::io::Error),
}

/// Longest trial (s).
const MAX_TRIAL_S: f64 = 30.0;

/// Runs one trial; `realtime` paces it at 1 kHz wall clock.
pub fn run_trial(
    config: &Config,
    model: &PandaModel,
    spec: &TrialSpec,
    record_profile: bool,
    realtime: bool,
) -> Result<TrialResult, TrialError> {
    let recording = Recording {
        profile: record_profile,
        trace: false,
    };
    run_trial_recorded(config, model, spec, recording, realtime)
}

/// [`run_trial`], recording what `recording` asks for.
pub fn run_trial_recorded(
    config: &Config,
    model: &PandaModel,
    spec: &TrialSpec,
    recording: Recording,
    realtime: bool,
) -> Result<TrialResult, TrialError> {
    run_trial_observed(config, model, spec, recording, realtime, &mut ())
}

/// A trial's parts, built for its spec: the world and the hand, the camera model, the
/// daemon's estimation and planner steps, the planner, and the sim arm's loop.
struct TrialStack {
    gripper: SimGripper,
    world: SimWorld,
    perception: PerceptionModel,
    trackers: ClassTrackers,
    step: PlannerStep,
    planner: Box<dyn TaskPlanner>,
    control: ControlLoop<SimRobot>,
    link: LoopLink,
    stale_after_s: f64,
}

/// The camera model's reused buffers.
#[derive(Default)]
struct Scratch {
    points: Vec<Vector3<f64>>,
    capsules: Vec<Capsule>,
    picture: Option<World>,
    arrived: Vec<(f64, Option<crate::estimate::Observation>)>,
}

/// The plan of `spec`'s scenario, placing at `place`.
fn planner_for(
    config: &Config,
    spec: &TrialSpec,
    place: Vector3<f64>,
) -> Result<Box<dyn TaskPlanner>, TrialError> {
    let s = &config.control.safety;
    Ok(match spec.scenario {
        Scenario::Static => Box::new(PickPlace::new(
            &config.tasks,
            &config.motion,
            spec.class,
            place,
            (s.workspace_min, s.workspace_max),
        )?),
        Scenario::Conveyor => Box::new(ConveyorGrasp::new(&config.tasks, spec.class, place)),
    })
}

impl TrialStack {
    /// Everything `spec` needs, seeded from its seed.
    fn build(config: &Config, model: &PandaModel, spec: &TrialSpec) -> Result<Self, TrialError> {
        let mut rng = SmallRng::seed_from_u64(spec.seed);
        let gripper = SimGripper::new(&config.gripper);
        let world = match spec.scenario {
            Scenario::Static => {
                SimWorld::new_static(&config.world, &gripper, spec.class, &mut rng)?
            }
            Scenario::Conveyor => {
                SimWorld::new_conveyor(&config.world, &gripper, spec.class, spec.speed, &mut rng)?
            }
        };
        let localizer = Localizer::new(&config.cameras, &config.localization)?;
        let mut perception = PerceptionModel::new(
            &config.world.perception,
            localizer,
            &config.cameras,
            spec.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 1,
        )?;
        if spec.fidelity == Fidelity::Render {
            let detector = assembly::detector::configured_detector(config)?;
            let options = RenderOptions {
                noise_std: config.capture.sim_noise as f32,
                seed: spec.seed,
            };
            perception = perception.rendering(detector, options);
        }
        let mut tracking = config.tracking.clone();
        tracking.seed = spec.seed;
        let trackers = ClassTrackers::new(spec.filter, &tracking, &[spec.class]);
        let stale_after_s = config.pipeline.stale_after_s;
        let planner = planner_for(config, spec, world.place_location())?;
        let virtual_clock = SimArm {
            pacing: Some(Pacing::Virtual),
            seed: Some(spec.seed),
        };
        let mut robot = assembly::sim_robot(config, model, virtual_clock);
        robot.set_external_torque(Box::new(world.hand_wrench().torque_source()));
        let (control, link) =
            ControlLoop::new(&config.control, &config.robot, model.clone(), robot)?;
        Ok(TrialStack {
            gripper,
            world,
            perception,
            trackers,
            step: PlannerStep::new(stale_after_s),
            planner,
            control,
            link,
            stale_after_s,
        })
    }

    /// The cameras while the object is in view: a frame of the arm where it is now when
    /// one is due, and the detections that arrived fed to the trackers; true when any did.
    fn see(&mut self, now: f64, model: &PandaModel, class: ObjectClass, s: &mut Scratch) -> bool {
        if self.perception.capture_due(now) {
            let q = JointVector::from(self.control.stats().q);
            if self.perception.renders() {
                let w = s.picture.insert(self.world.render_world());
                let opening = self.world.finger_opening();
                panda_render_parts(model, &q, opening, &mut s.capsules, &mut w.robot);
            } else {
                panda_capsules(model, &q, &mut s.capsules);
            }
        }
        let scene = FrameScene {
            object: self.world.object(),
            capsules: &s.capsules,
            world: s.picture.as_ref(),
        };
        perceive(
            now,
            class,
            &mut self.perception,
            &scene,
            &mut self.trackers,
            &mut s.points,
            &mut s.arrived,
        )
    }
}

/// The hand's state (open and empty when it cannot be read).
fn hand_state(gripper: &mut SimGripper) -> GripperState {
    gripper.state().unwrap_or(GripperState {
        opening: 1.0,
        moving: false,
        holding: false,
    })
}

/// What the hand closing at `now` (TCP pose `tcp`, loop state `st`) tells about the grasp.
fn note_grasp(
    result: &mut TrialResult,
    outcome: GraspOutcome,
    tcp: &Isometry3<f64>,
    st: &LoopStats,
    object_position: Vector3<f64>,
    track: Option<&ObjectTrack>,
    now: f64,
) {
    let err = (tcp.translation.vector - object_position).norm();
    result.grasp_error_m.get_or_insert(err);
    let local = tcp.inverse_transform_point(&object_position.into());
    result
        .grasp_offset_m
        .get_or_insert([local.x, local.y, local.z]);
    result
        .tracking_error_at_grasp_m
        .get_or_insert(st.position_error_m);
    if let Some(track) = track {
        let e = track.predict(now) - object_position;
        result.estimate_error_m.get_or_insert([e.x, e.y, e.z]);
    }
    if outcome == GraspOutcome::Captured {
        result.grasped = true;
    }
}

/// Why the loop is no longer tracking, if it is not.
fn left_tracking(st: &LoopStats) -> Option<String> {
    (st.mode != LoopMode::Tracking).then(|| match st.rest_reason {
        Some(RestReason::Safety(v)) => format!("safety stop: {v}"),
        Some(RestReason::Driver(kind)) => format!("driver error `{kind}`"),
        Some(other) => format!("the loop left tracking: {other:?}"),
        None => format!("the loop left tracking (mode {:?})", st.mode),
    })
}

/// Done once the released object has come to rest (the planner may still be returning the
/// arm), or on the first collision or slip, or when the object ran off the belt.
fn world_over(world: &SimWorld) -> bool {
    world.settled()
        || world.fell_off()
        || matches!(
            world.failure(),
            Some(WorldFailure::Collision | WorldFailure::Slipped)
        )
}

/// The verdict once the ticks ended: placed, success and the failure reason, and the
/// counters of the camera model and the loop.
fn finish(
    mut result: TrialResult,
    world: &SimWorld,
    perception: &PerceptionModel,
    stats: &LoopStats,
) -> TrialResult {
    if world.fell_off() && result.abort.is_none() && !result.grasped {
        result.abort = Some("the object ran off the end of the belt".into());
    }
    result.placed = world.placed();
    result.success = result.grasped
        && result.placed
        && world.failure().is_none()
        && result.safety_stop.is_none();
    result.failure = classify(&TrialFacts {
        world: world.failure().map(|w| match w {
            WorldFailure::MissedGrasp => FailureReason::MissedGrasp,
            WorldFailure::Slipped => FailureReason::Slipped,
            WorldFailure::Collision => FailureReason::Collision,
            WorldFailure::Misplaced => FailureReason::Misplaced,
        }),
        safety_stop: result.safety_stop.as_deref(),
        abort: result.abort.as_deref(),
        fell_off: world.fell_off(),
        grasped: result.grasped,
        placed: result.placed,
    });
    if result.success {
        result.failure = None;
    }
    result.perception = perception.stats();
    result.sim_time_s = stats.time_s;
    result.deadline_misses = stats.deadline_misses;
    result.follow_filtered = stats.follow_filtered;
    result
}

/// [`run_trial_recorded`] with `observer` shown every tick.
pub fn run_trial_observed(
    config: &Config,
    model: &PandaModel,
    spec: &TrialSpec,
    recording: Recording,
    realtime: bool,
    observer: &mut dyn TrialObserver,
) -> Result<TrialResult, TrialError> {
    let mut t = TrialStack::build(config, model, spec)?;
    let stop = AtomicBool::new(false);
    let mut scratch = Scratch::default();
    let mut result = TrialResult::default();
    let frame_period = 1.0 / config.world.perception.fps;
    let mut next_frame = 0.0;
    let mut phase: &'static str = "waiting";
    let max_ticks = (MAX_TRIAL_S * 1000.0) as u64;
    let mut tracker_changed = false;
    let mut object: Option<ObjectTrack> = None;
    let start_ns = crate::control::clock::now_ns();
    for tick in 0..max_ticks {
        let now = tick as f64 * 0.001;
        let seeing_now = !t.world.is_held() && t.world.released_at().is_none();
        if seeing_now {
            tracker_changed |= t.see(now, model, spec.class, &mut scratch);
        }
        // The tracker is queried only when it changed (a particle filter's estimate and
        // prediction cost a pass over all particles); between frames the planner
        // extrapolates with the track's constant-acceleration model.
        let tracker_updated = tracker_changed;
        if tracker_changed {
            tracker_changed = false;
            object = t.trackers.select(now, t.stale_after_s);
        }
        let stats = *t.control.stats();
        let gstate = hand_state(&mut t.gripper);
        if recording.trace && now + 1e-9 >= next_frame {
            next_frame += frame_period;
            result.trace.push(TraceRow {
                t: now,
                object: t.world.object().position.into(),
                estimate: object.map(|o| o.predict(now).into()),
                tcp: stats.position,
                finger_width: gstate.opening * HAND_STROKE_M,
                cameras_seeing: if seeing_now {
                    t.perception.last_capture_cameras()
                } else {
                    0
                },
                phase,
            });
        }
        let view = StepView {
            now_s: now,
            stats,
            gripper: gstate,
            track: object,
            shift_s: 0.0,
        };
        let status = t.step.step(
            t.planner.as_mut(),
            &mut t.link,
            &mut t.gripper,
            &view,
            &mut |_| {},
        );
        let previous = phase;
        phase = phase_of(&status);
        if recording.profile && (phase != previous || result.steps.is_empty()) {
            result.steps.push((phase, now));
        }
        t.control.run(&stop, Some(1));
        let st = *t.control.stats();
        observer.tick(&TrialTick {
            now,
            stats: &st,
            gripper: gstate,
            object: (spec.class, t.world.object().position),
            track: object,
            tracker_updated,
            phase,
            meeting_point: t.planner.meeting_point(),
            motion: t.planner.current_motion(),
            tracker: t.trackers.tracker_of(spec.class),
        });
        let tcp = Isometry3::from_parts(
            Translation3::from(Vector3::from(st.position)),
            unit_quaternion_xyzw(st.orientation),
        );
        if let Some(outcome) = t.world.step(0.001, &tcp, &mut t.gripper)? {
            let position = t.world.object().position;
            note_grasp(
                &mut result,
                outcome,
                &tcp,
                &st,
                position,
                object.as_ref(),
                now,
            );
        }
        if recording.profile && tick % 10 == 0 {
            result.profile.push(ProfileSample {
                t: now,
                position: st.position,
                desired: t.step.last_target().map(Into::into),
                orientation: st.orientation,
            });
        }
        if let Some(why) = left_tracking(&st) {
            result.safety_stop = Some(why);
            break;
        }
        if let TaskStatus::Aborted(why) = &status {
            result.abort = Some(why.clone());
            break;
        }
        if t.world.released_at().is_some() {
            result.cycle_time_s.get_or_insert(now);
        }
        if world_over(&t.world) {
            break;
        }
        if matches!(status, TaskStatus::Done) && t.world.released_at().is_none() {
            break;
        }
        if realtime {
            crate::control::clock::sleep_until_ns(start_ns + (tick + 1) * 1_000_000, 200_000);
        }
    }
    Ok(finish(result, &t.world, &t.perception, t.control.stats()))
}
