//! The planner thread: steps the [`TaskPlanner`] at `pipeline.planner_rate_hz`, sends its
//! actions (commands to the 1 kHz loop through [`LoopLink`], hand commands to the gripper
//! it owns), and guards the arm against stale estimates and loop faults.
//!
//! Each step: read the loop's newest state → update the host → robot clock map
//! ([`super::clock`]) → read the newest track (host time) and express it in robot time →
//! [`StaleGuard`] → [`TaskPlanner::step`] → filter the actions → send them. The part from
//! the guard on is [`PlannerStep`], which the batch trials (`crate::experiment::trial`)
//! run on their virtual clock too.
//!
//! **Stale estimates.** A track whose age `now − t` exceeds `pipeline.stale_after_s` is
//! not handed to the planner (`object = None`). On the step the estimate goes stale, if the
//! last set-point sent to the loop lies closer to the object than the arm (it still pulls
//! the arm toward where the object was), the guard sends `Track(current pose)`: the arm is
//! held where it is. While stale (and the hand holds
//! nothing), a `Track` or `Follow` command whose position is closer to the stale object
//! position `p_o` than the arm is, `|p_cmd − p_o| < |p_arm − p_o| − 5 mm`, is dropped and
//! counted: nothing moves toward a stale target, while retreating stays possible. When the
//! hand lets go of an object it held, its pre-grasp position is forgotten
//! ([`StaleGuard::released`]): the object is no longer there, and the retreat after a place
//! must not be dropped for moving toward where it once was.
//! Except during an occlusion the planner planned
//! ([`TaskPlanner::planned_occlusion_until`]: the hand over the object hides it, the
//! conveyor plan follows its prediction): the estimate going stale is then expected, the
//! arm is not held and the planner's commands pass; the planner itself gives up when the
//! loss outlasts the occlusion or a new estimate shows the object off its path.
//!
//! **Loop faults.** When the loop went to rest for a fault (safety violation, driver
//! error, deadline misses) the reason is reported once and the planner is no longer
//! stepped: the loop holds the arm at rest and ignores tracking commands after a fault.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::Vector3;

use super::clock::RobotClock;
use super::operator::{OperatorState, in_robot_time};
use super::status::{EventKind, Shared, Throttle};
use super::tap::{PlannerSample, PlannerTap};
use crate::control::clock;
use crate::control::handoff::HandoffReader;
use crate::control::{CartesianTarget, ControlCommand, LoopLink, LoopMode, LoopStats, RestReason};
use crate::gripper::{Gripper, GripperError, GripperState};
use crate::plan::task::{ObjectTrack, PlannerAction, PlannerInput, TaskPlanner, TaskStatus};

/// Margin (m) by which a command must not approach a stale target.
pub const APPROACH_MARGIN_M: f64 = 0.005;

/// What the guard noticed at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GuardChange {
    /// Nothing new.
    None,
    /// The estimate went stale (or was lost) at this step: the last fresh track and its age.
    BecameStale {
        /// The last fresh track (robot time).
        last: ObjectTrack,
        /// Its age now (s).
        age_s: f64,
    },
    /// A fresh estimate arrived after a stale one.
    BecameFresh,
}

/// The stale-estimate guard (pure; see the module doc).
#[derive(Debug, Clone, Copy)]
pub struct StaleGuard {
    stale_after_s: f64,
    last_fresh: Option<ObjectTrack>,
    stale: bool,
    planned_occlusion: bool,
}

impl StaleGuard {
    /// Tracks older than `stale_after_s` are stale.
    pub fn new(stale_after_s: f64) -> Self {
        StaleGuard {
            stale_after_s,
            last_fresh: None,
            stale: false,
            planned_occlusion: false,
        }
    }

    /// Whether the planner follows the object through an occlusion it planned now (see
    /// the module doc): while set, no command counts as approaching the stale target.
    pub fn set_planned_occlusion(&mut self, planned: bool) {
        self.planned_occlusion = planned;
    }

    /// Whether a planned occlusion is set.
    pub fn in_planned_occlusion(&self) -> bool {
        self.planned_occlusion
    }

    /// The hand let go of the object: its last fresh position is where it was before the
    /// pick, not where it is now, so it is forgotten (commands may move anywhere until a
    /// fresh estimate arrives; the retreat after a place must not be dropped).
    pub fn released(&mut self) {
        self.last_fresh = None;
        self.stale = false;
    }

    /// Whether the target is stale now.
    pub fn is_stale(&self) -> bool {
        self.stale
    }

    /// The object to hand to the planner for `track` at robot time `now_s`, and what changed.
    pub fn observe(
        &mut self,
        track: Option<ObjectTrack>,
        now_s: f64,
    ) -> (Option<ObjectTrack>, GuardChange) {
        let fresh = track.filter(|t| {
            let age = t.age(now_s);
            age.is_finite() && age <= self.stale_after_s && t.position.iter().all(|v| v.is_finite())
        });
        match (fresh, self.stale) {
            (Some(t), true) => {
                self.stale = false;
                self.last_fresh = Some(t);
                (Some(t), GuardChange::BecameFresh)
            }
            (Some(t), false) => {
                self.last_fresh = Some(t);
                (Some(t), GuardChange::None)
            }
            (None, false) => match self.last_fresh {
                Some(last) => {
                    self.stale = true;
                    (
                        None,
                        GuardChange::BecameStale {
                            last,
                            age_s: last.age(now_s),
                        },
                    )
                }
                None => (None, GuardChange::None),
            },
            (None, true) => (None, GuardChange::None),
        }
    }

    /// Whether a set-point at `target` is closer to the stale object than the arm at `arm`
    /// is (by more than [`APPROACH_MARGIN_M`]); false while the estimate is fresh, and
    /// during a planned occlusion.
    pub fn approaches(&self, target: &Vector3<f64>, arm: &Vector3<f64>) -> bool {
        if self.planned_occlusion {
            return false;
        }
        let (true, Some(last)) = (self.stale, self.last_fresh) else {
            return false;
        };
        let p = last.position;
        (target - p).norm() < (arm - p).norm() - APPROACH_MARGIN_M
    }

    /// Whether `action` may be sent with the arm at `arm` and the hand `holding`.
    pub fn allows(&self, action: &PlannerAction, arm: &Vector3<f64>, holding: bool) -> bool {
        if holding {
            return true;
        }
        match target_of(action) {
            Some(target) => !self.approaches(&target, arm),
            None => true,
        }
    }
}

/// The position a `Track` or `Follow` action sends the arm to.
pub fn target_of(action: &PlannerAction) -> Option<Vector3<f64>> {
    match action {
        PlannerAction::Control(ControlCommand::Track(t)) => Some(t.position),
        PlannerAction::Control(ControlCommand::Follow(p)) => Some(p.target.position),
        _ => None,
    }
}

/// The pose the loop reports, as a target that keeps the arm where it is.
pub fn hold_here(stats: &LoopStats) -> CartesianTarget {
    stats.target_here(None)
}

/// Why the loop's rest is a fault, if it is one.
pub fn fault_reason(stats: &LoopStats) -> Option<String> {
    match stats.rest_reason? {
        RestReason::Safety(v) => Some(format!("safety: {v}")),
        RestReason::Driver(kind) => Some(format!(
            "driver error `{kind}` ({} so far)",
            stats.driver_errors
        )),
        RestReason::StopRequested | RestReason::Commanded => None,
    }
}

fn status_text(s: &TaskStatus) -> String {
    match s {
        TaskStatus::Waiting => "waiting".into(),
        TaskStatus::Running(step) => format!("step `{step}`"),
        TaskStatus::Done => "done".into(),
        TaskStatus::Aborted(why) => format!("aborted ({why})"),
    }
}

/// What a planner step sees, in task time (the planner thread's: robot time with the time
/// the planner was held taken out; a batch trial's: its virtual time).
#[derive(Debug, Clone, Copy)]
pub struct StepView {
    /// Task time (s).
    pub now_s: f64,
    /// The loop's newest statistics.
    pub stats: LoopStats,
    /// The hand's newest state.
    pub gripper: GripperState,
    /// The newest track (its time in task time), fresh or not.
    pub track: Option<ObjectTrack>,
    /// Task time minus robot time (s): streamed points are shifted by it before they are sent.
    pub shift_s: f64,
}

/// What a planner step noticed, for its caller to report (the thread: events and counters).
#[derive(Debug)]
pub enum StepEvent<'a> {
    /// The estimate went stale at this step.
    BecameStale {
        /// The last fresh track.
        last: ObjectTrack,
        /// Its age now (s).
        age_s: f64,
        /// The last set-point pulled the arm toward the stale object, so the arm was held.
        pulled: bool,
        /// The hand holds the object (every command passes).
        holding: bool,
        /// The planner planned this occlusion (its commands pass).
        planned_occlusion: bool,
    },
    /// A fresh estimate arrived after a stale one.
    BecameFresh,
    /// A command toward the stale target was dropped.
    Blocked,
    /// A hand command failed.
    GripperFailed {
        /// The command.
        action: &'a PlannerAction,
        /// Why.
        error: GripperError,
    },
}

/// The planner stage's work at one step, on either clock (the planner thread's, a batch
/// trial's virtual one): the [`StaleGuard`], one [`TaskPlanner::step`], and the actions the
/// guard lets through sent to the loop and the hand (see the module doc).
#[derive(Debug)]
pub struct PlannerStep {
    guard: StaleGuard,
    /// Whether the hand held the object at the last step.
    held: bool,
    last_target: Option<Vector3<f64>>,
    actions: Vec<PlannerAction>,
}

impl PlannerStep {
    /// Tracks older than `stale_after_s` are stale.
    pub fn new(stale_after_s: f64) -> Self {
        PlannerStep {
            guard: StaleGuard::new(stale_after_s),
            held: false,
            last_target: None,
            actions: Vec::with_capacity(16),
        }
    }

    /// The last position sent to the loop (a `Track` or `Follow` target, or the pose the
    /// guard held the arm at), if any.
    pub fn last_target(&self) -> Option<Vector3<f64>> {
        self.last_target
    }

    /// One step: guards `view.track`, steps `planner`, sends the actions it may to `link`
    /// and `gripper`; `on_event` hears what happened, in order.
    pub fn step(
        &mut self,
        planner: &mut dyn TaskPlanner,
        link: &mut LoopLink,
        gripper: &mut dyn Gripper,
        view: &StepView,
        on_event: &mut dyn FnMut(StepEvent<'_>),
    ) -> TaskStatus {
        let now = view.now_s;
        let stats = &view.stats;
        let holding = view.gripper.holding;
        if self.held && !holding {
            self.guard.released();
        }
        self.held = holding;
        let (object, change) = self.guard.observe(view.track, now);
        self.guard.set_planned_occlusion(
            planner
                .planned_occlusion_until()
                .is_some_and(|until| now <= until),
        );
        let arm = Vector3::from(stats.position);
        match change {
            GuardChange::BecameStale { last, age_s } => {
                // Stop a set-point that still pulls the arm toward the stale object.
                let pulled = !holding
                    && self
                        .last_target
                        .is_some_and(|t| self.guard.approaches(&t, &arm));
                if pulled && stats.mode == LoopMode::Tracking {
                    link.send(ControlCommand::Track(hold_here(stats)));
                    self.last_target = Some(arm);
                }
                on_event(StepEvent::BecameStale {
                    last,
                    age_s,
                    pulled,
                    holding,
                    planned_occlusion: self.guard.in_planned_occlusion(),
                });
            }
            GuardChange::BecameFresh => on_event(StepEvent::BecameFresh),
            GuardChange::None => {}
        }
        let input = PlannerInput {
            now_s: now,
            loop_stats: *stats,
            gripper: view.gripper,
            object,
        };
        self.actions.clear();
        let status = planner.step(&input, &mut self.actions);
        for action in &self.actions {
            if !self.guard.allows(action, &arm, holding) {
                on_event(StepEvent::Blocked);
                continue;
            }
            let result = match in_robot_time(action, view.shift_s) {
                PlannerAction::Control(c) => {
                    link.send(c);
                    if let Some(t) = target_of(action) {
                        self.last_target = Some(t);
                    }
                    Ok(())
                }
                PlannerAction::OpenGripper => gripper.open(),
                PlannerAction::CloseGripper => {
                    // The hand is told what it grasps: the class's typical size across
                    // the fingers (the smaller horizontal extent).
                    let width = view.track.as_ref().map(|t| {
                        let s = t.class.typical_size();
                        s[0].min(s[1])
                    });
                    width
                        .map_or(Ok(()), |w| gripper.set_object_width(w))
                        .and_then(|()| gripper.close())
                }
            };
            if let Err(error) = result {
                on_event(StepEvent::GripperFailed { action, error });
            }
        }
        status
    }
}

/// Reports what a [`PlannerStep`] noticed: events, the stale flag and the dropped
/// commands' counter (`blocked_reported`: the first drop since the estimate went stale
/// was reported).
fn report(event: StepEvent<'_>, shared: &Shared, stale_after_s: f64, blocked_reported: &mut bool) {
    match event {
        StepEvent::BecameStale {
            last,
            age_s,
            pulled,
            holding,
            planned_occlusion,
        } => {
            *blocked_reported = false;
            // While the hand holds the object the guard lets every command
            // through (the object moves with the hand; the cameras may not see
            // it in the hand), so the message must not claim commands are
            // dropped.
            let consequence = if holding {
                "; the hand holds it, so the carry goes on".to_string()
            } else if planned_occlusion {
                "; the hand hides it as planned, so the planner follows its prediction".to_string()
            } else {
                format!(
                    "{} and commands toward ({:.3}, {:.3}, {:.3}) m are dropped",
                    if pulled {
                        ", the arm is held where it is,"
                    } else {
                        ""
                    },
                    last.position.x,
                    last.position.y,
                    last.position.z
                )
            };
            shared.event(
                    "planner",
                    EventKind::EstimateStale,
                    format!(
                        "estimate of the {} is stale (age {age_s:.2} s > {stale_after_s:.2} s): the planner gets no object{consequence}",
                        last.class.name(),
                    ),
                );
            shared.update_planner(|p| p.object_stale = true);
        }
        StepEvent::BecameFresh => {
            shared.event(
                "planner",
                EventKind::EstimateFresh,
                "fresh estimate again".into(),
            );
            shared.update_planner(|p| p.object_stale = false);
        }
        StepEvent::Blocked => {
            shared.blocked_commands.fetch_add(1, Ordering::Relaxed);
            if !*blocked_reported {
                *blocked_reported = true;
                shared.event(
                    "planner",
                    EventKind::CommandBlocked,
                    "dropped a planner command that moves the arm toward the stale target".into(),
                );
            }
        }
        StepEvent::GripperFailed { action, error } => shared.event(
            "planner",
            EventKind::GripperError,
            format!("gripper command {action:?} failed: {error}"),
        ),
    }
}

/// The hand's state, published; `None` (reported at most once a second) when it cannot
/// be read.
fn read_gripper(
    gripper: &mut dyn Gripper,
    shared: &Shared,
    throttle: &mut Throttle,
    host_s: f64,
) -> Option<GripperState> {
    match gripper.state() {
        Ok(s) => {
            shared.update_planner(|p| p.gripper = Some(s));
            Some(s)
        }
        Err(e) => {
            if throttle.allow(host_s).is_some() {
                shared.event(
                    "planner",
                    EventKind::GripperError,
                    format!("reading the gripper: {e}"),
                );
            }
            None
        }
    }
}

/// Reports that the loop rested for a fault and the planner stops stepping.
fn report_fault(shared: &Shared, why: String) {
    shared.event(
        "control",
        EventKind::LoopFault,
        format!(
            "the control loop brought the arm to rest: {why}; it holds the arm there \
             and the planner is no longer stepped (after checking the cause, \
             `graspd ctl recover` goes on)"
        ),
    );
    shared.update_planner(|p| p.paused = Some(why));
}

/// Reports a new task status `to` (after `after_s` in `from`).
fn report_task_step(shared: &Shared, from: &TaskStatus, to: &TaskStatus, after_s: f64) {
    shared.task_ended(to);
    shared.event(
        "planner",
        EventKind::TaskStep,
        format!(
            "task: {} → {} (after {:.2} s)",
            status_text(from),
            status_text(to),
            after_s
        ),
    );
}

/// What the planner thread owns.
pub struct PlannerStage {
    /// The task planner.
    pub planner: Box<dyn TaskPlanner>,
    /// The loop's command and statistics ends.
    pub link: LoopLink,
    /// The hand.
    pub gripper: Box<dyn Gripper>,
    /// The newest track from the estimation thread (host time).
    pub tracks: HandoffReader<Option<ObjectTrack>>,
    /// Steps per second.
    pub rate_hz: f64,
    /// `pipeline.stale_after_s`.
    pub stale_after_s: f64,
    /// A person's requests ([`super::operator`]); `None` = none are taken.
    pub operator: Option<crossbeam_channel::Receiver<super::operator::OperatorRequest>>,
    /// The hand's state and the meeting point to a recorder.
    pub tap: PlannerTap,
}

/// What the planner thread hands back when it stops.
pub struct PlannerEnd {
    /// The loop's ends (the pipeline reads the loop's last statistics through it).
    pub link: LoopLink,
    /// The hand.
    pub gripper: Box<dyn Gripper>,
    /// The planner.
    pub planner: Box<dyn TaskPlanner>,
}

impl PlannerStage {
    /// Runs until `stop` is set.
    pub fn run(mut self, shared: Arc<Shared>, stop: Arc<AtomicBool>) -> PlannerEnd {
        let period_ns = (1e9 / self.rate_hz.clamp(1.0, 1000.0)) as u64;
        let mut next = clock::now_ns();
        let mut robot_clock = RobotClock::new();
        let mut step = PlannerStep::new(self.stale_after_s);
        let mut gripper_state = GripperState {
            opening: 1.0,
            moving: false,
            holding: false,
        };
        let mut gripper_throttle = Throttle::new(1.0);
        let mut last_status = TaskStatus::Waiting;
        let mut status_since = clock::now_ns() as f64 * 1e-9;
        let mut paused = false;
        let mut operator = OperatorState::new(self.operator.take());
        let mut blocked_reported = false;
        while !stop.load(Ordering::Relaxed) {
            next += period_ns;
            let now_ns = clock::now_ns();
            if next < now_ns {
                next = now_ns; // overran: do not try to catch up
            }
            clock::sleep_until_ns(next, 0);
            let host = clock::now_ns() as f64 * 1e-9;
            let stats = self.link.stats();
            shared.set_loop_stats(stats);
            if stats.ticks == 0 {
                continue; // the loop has not ticked yet
            }
            if self.tap.due(host) {
                self.tap.offer(PlannerSample {
                    t: host,
                    loop_stats: stats,
                    gripper: gripper_state,
                    meeting_point: self.planner.meeting_point(),
                });
            }
            robot_clock.observe(stats.host_time_s, stats.time_s);
            operator.poll(
                &mut self.link,
                &stats,
                &last_status,
                &mut paused,
                &shared,
                host,
            );
            let offset = robot_clock.offset().unwrap_or(0.0);

            if !paused && let Some(why) = fault_reason(&stats) {
                paused = true;
                report_fault(&shared, why);
            }
            let held = paused || operator.is_paused();
            operator.clock(held, host);
            if held {
                continue;
            }
            // Task time: robot time with the time the planner was held taken out.
            let offset = offset + operator.shift_s();
            let now = host - offset;

            if let Some(s) =
                read_gripper(self.gripper.as_mut(), &shared, &mut gripper_throttle, host)
            {
                gripper_state = s;
            }

            let track = self.tracks.read().map(|mut t| {
                t.t -= offset;
                t
            });
            let view = StepView {
                now_s: now,
                stats,
                gripper: gripper_state,
                track,
                shift_s: operator.shift_s(),
            };
            let stale_after_s = self.stale_after_s;
            let status = step.step(
                self.planner.as_mut(),
                &mut self.link,
                self.gripper.as_mut(),
                &view,
                &mut |event| report(event, &shared, stale_after_s, &mut blocked_reported),
            );
            self.tap
                .offer_motion(host, now, self.planner.current_motion());
            shared.planner_steps.fetch_add(1, Ordering::Relaxed);
            let changed = status != last_status;
            operator.after_step(changed, &status, &shared);
            if changed {
                report_task_step(&shared, &last_status, &status, host - status_since);
                status_since = host;
                last_status = status.clone();
                shared.update_planner(|p| p.status = status);
            }
        }
        PlannerEnd {
            link: self.link,
            gripper: self.gripper,
            planner: self.planner,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::object::ObjectClass;
    use nalgebra::UnitQuaternion;

    fn track(t: f64, p: [f64; 3]) -> ObjectTrack {
        ObjectTrack {
            class: ObjectClass::Orange,
            t,
            position: Vector3::from(p),
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        }
    }

    fn track_cmd(p: [f64; 3]) -> PlannerAction {
        PlannerAction::Control(ControlCommand::Track(CartesianTarget {
            position: Vector3::from(p),
            orientation: UnitQuaternion::identity(),
            gains: None,
        }))
    }

    #[test]
    fn hands_over_fresh_tracks_and_withholds_stale_ones() {
        let mut g = StaleGuard::new(0.5);
        assert_eq!(g.observe(None, 0.0), (None, GuardChange::None));
        let t = track(1.0, [0.7, 0.3, 0.04]);
        assert_eq!(g.observe(Some(t), 1.2), (Some(t), GuardChange::None));
        // The same track ages past the limit.
        let (obj, change) = g.observe(Some(t), 1.6);
        assert_eq!(obj, None);
        assert!(
            matches!(change, GuardChange::BecameStale { age_s, .. } if (age_s - 0.6).abs() < 1e-9)
        );
        assert!(g.is_stale());
        assert_eq!(g.observe(None, 1.7), (None, GuardChange::None));
        let t2 = track(1.65, [0.7, 0.3, 0.04]);
        assert_eq!(
            g.observe(Some(t2), 1.7),
            (Some(t2), GuardChange::BecameFresh)
        );
        // A lost track (None) after a fresh one is stale too.
        assert!(matches!(
            g.observe(None, 1.8).1,
            GuardChange::BecameStale { .. }
        ));
        // Non-finite positions are never handed over.
        let mut g = StaleGuard::new(0.5);
        assert_eq!(
            g.observe(Some(track(1.0, [f64::NAN, 0.0, 0.0])), 1.0).0,
            None
        );
    }

    #[test]
    fn blocks_only_commands_toward_the_stale_target() {
        let mut g = StaleGuard::new(0.5);
        let object = [0.7, 0.3, 0.04];
        g.observe(Some(track(0.0, object)), 0.1);
        let arm = Vector3::new(0.4, 0.0, 0.5);
        let toward = track_cmd([0.55, 0.15, 0.3]);
        let away = track_cmd([0.3, -0.1, 0.6]);
        assert!(g.allows(&toward, &arm, false), "fresh: anything goes");
        g.observe(None, 1.0);
        assert!(!g.allows(&toward, &arm, false));
        assert!(g.allows(&away, &arm, false));
        assert!(g.allows(&toward, &arm, true), "carrying the object");
        assert!(g.allows(&PlannerAction::CloseGripper, &arm, false));
        assert!(g.allows(&PlannerAction::Control(ControlCommand::Rest), &arm, false));
        // Staying put is allowed (within the margin).
        assert!(g.allows(&track_cmd([0.4, 0.0, 0.5]), &arm, false));
        assert!(g.approaches(&Vector3::new(0.55, 0.15, 0.3), &arm));
        assert!(!g.approaches(&Vector3::new(0.4, 0.0, 0.5), &arm));
        let fresh = StaleGuard::new(0.5);
        assert!(!fresh.approaches(&Vector3::new(0.55, 0.15, 0.3), &arm));
        // The planner follows the object through an occlusion it planned: let through.
        g.set_planned_occlusion(true);
        assert!(g.allows(&toward, &arm, false));
        assert!(!g.approaches(&Vector3::new(0.55, 0.15, 0.3), &arm));
        g.set_planned_occlusion(false);
        assert!(!g.allows(&toward, &arm, false), "blocked again after it");
        // After the hand let go of the object, its old position no longer blocks anything,
        // until a fresh estimate is stale again.
        g.released();
        assert!(!g.is_stale());
        assert!(
            g.allows(&toward, &arm, false),
            "released: the object is not there"
        );
        assert_eq!(g.observe(None, 2.0), (None, GuardChange::None));
        assert!(g.allows(&toward, &arm, false));
        g.observe(Some(track(2.0, object)), 2.1);
        g.observe(None, 3.0);
        assert!(
            !g.allows(&toward, &arm, false),
            "a new estimate guards again"
        );
    }

    #[test]
    fn fault_reasons_name_the_cause() {
        let mut s = LoopStats::default();
        assert_eq!(fault_reason(&s), None);
        s.rest_reason = Some(RestReason::StopRequested);
        assert_eq!(fault_reason(&s), None);
        s.rest_reason = Some(RestReason::Driver("injected"));
        s.driver_errors = 1;
        assert!(
            fault_reason(&s)
                .expect("fault")
                .contains("driver error `injected`")
        );
        s.rest_reason = Some(RestReason::Safety(
            crate::control::safety::SafetyViolation::DeadlineMisses { consecutive: 5 },
        ));
        assert!(
            fault_reason(&s)
                .expect("fault")
                .contains("5 consecutive missed")
        );
    }

    #[test]
    fn hold_here_is_the_reported_pose() {
        let s = LoopStats {
            position: [0.3, 0.1, 0.5],
            orientation: [1.0, 0.0, 0.0, 0.0],
            ..LoopStats::default()
        };
        let t = hold_here(&s);
        assert_eq!(t.position, Vector3::new(0.3, 0.1, 0.5));
        assert!((t.orientation.angle() - std::f64::consts::PI).abs() < 1e-12);
    }
}
