//! The static pick-and-place plan of paper A §4.2 (SPEC §7), one object:
//!
//! 1. move the hand to the object's X only;
//! 2. turn it to the pick-up orientation (difference-based DMP of the class's pick demo);
//! 3. move to the object's Y and Z (top approach: above it, the fingers turned to close
//!    along `[tasks] top_closing_axis`, then down; side approach: at the height the hand
//!    is at to above a point short of it, down level with it, then in along +y);
//! 4. close the hand; fingers that stop without holding the object end the plan;
//! 5. lift, carry to above the place location;
//! 6. turn to the place orientation (the place demo's DMP, started so that it ends at
//!    the place location, or above it), lower the object onto the place location (its
//!    centre when it stands on the table, `[world.place]`), open the hand and back out
//!    of it along the approach;
//! 7. return to the start pose.
//!
//! The object's position the plan goes to is the mean of the estimates from the plan's
//! start until the approach starts, while the arm is out of the cameras' way (see
//! `Step::refines`); after that the hand covers the object in one camera.
//!
//! Point-to-point moves are minimum-jerk segments ([`super::segment`]); every motion
//! is streamed to the loop as pose + twist + acceleration points. Each step is logged
//! (`tracing`, debug level) with its timing and kept in [`PickPlace::log`].

use nalgebra::{UnitQuaternion, Vector3};

use super::TasksConfig;
use super::grasp_point::{
    blocked, grasp_offset, grasp_orientation, recentred, top_grasp_orientation,
};
use super::hand_wait::{closing_stuck, opening_stuck};
use super::moves::{Move, NamedDmp, PlanError};
pub use super::step_log::StepRecord;
use super::step_log::{PlanStep, StepLog};
use super::task::{
    CurrentMotion, PlannerAction, PlannerInput, TaskPlanner, TaskStatus, retreat_upward,
};
use crate::control::ControlCommand;
use crate::motion::Pose;
use crate::object::ObjectClass;

/// Before the end of a move in is judged (blocked or not), the arm must have come to
/// rest: every joint slower than this (rad/s; 0.02 rad/s at the 0.5 m to the hand is
/// 1 cm/s). A hand still sliding down the object's side is not blocked yet, and one
/// re-centred while the object it pushed still rolls is re-centred on the wrong place (a
/// static orange trial re-centred 13 mm off, then tripped the joint-velocity guard).
const STILL_RAD_S: f64 = 0.02;
/// … waiting for that at most this long (s) after the move in's settle time.
const STILL_WAIT_S: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    WaitObject,
    MoveX,
    PickOrientation,
    Approach,
    Descend,
    MoveIn,
    Regrasp,
    Grasp,
    Lift,
    Carry,
    PlaceOrientation,
    Lower,
    Release,
    Retreat,
    Return,
    Done,
    Aborted,
}

impl PlanStep for Step {
    fn name(self) -> &'static str {
        Step::name(self)
    }
}

impl Step {
    /// True while the plan averages fresh estimates into the object's position: until
    /// the approach starts. Then the hand comes over (orange) or beside (bottle) the
    /// object and covers it in one camera, and a single camera's estimate drifts along
    /// that camera's depth (the top camera's view lost over the orange: y off by 7 mm,
    /// then 20 mm in 0.7 s, `graspd sim --scenario static --objects orange --trials 60
    /// --seed 1 --trace DIR`, trial 1), while the mean of the two cameras' estimates
    /// before it is off by the cameras' calibration only.
    fn refines(self) -> bool {
        matches!(self, Step::MoveX | Step::PickOrientation)
    }

    fn name(self) -> &'static str {
        match self {
            Step::WaitObject => "wait for object",
            Step::MoveX => "1 move to object X",
            Step::PickOrientation => "2 pick orientation (DMP)",
            Step::Approach => "3a approach",
            Step::Descend => "3a descend beside the object",
            Step::MoveIn => "3b move to object Y, Z",
            Step::Regrasp => "3c back out and re-centre",
            Step::Grasp => "4 grasp",
            Step::Lift => "5a lift",
            Step::Carry => "5b carry to place",
            Step::PlaceOrientation => "6a place orientation (DMP)",
            Step::Lower => "6b lower to place",
            Step::Release => "6c release",
            Step::Retreat => "6d retreat",
            Step::Return => "7 return",
            Step::Done => "done",
            Step::Aborted => "aborted",
        }
    }
}

/// Streams moves one after another.
#[derive(Debug, Clone, Default)]
pub(crate) struct MoveRunner {
    current: Option<(Move, f64)>,
    started: u64,
}

impl MoveRunner {
    pub(crate) fn start(&mut self, m: Move, now: f64) {
        self.current = Some((m, now));
        self.started += 1;
    }
    /// The move streamed last ([`TaskPlanner::current_motion`]).
    pub(crate) fn current(&self) -> Option<CurrentMotion<'_>> {
        let (motion, start_s) = self.current.as_ref()?;
        Some(CurrentMotion {
            serial: self.started,
            start_s: *start_s,
            motion,
        })
    }
    /// Streams the current move; true once it (and `settle` s after it) is over.
    pub(crate) fn stream(
        &mut self,
        now: f64,
        settle: f64,
        actions: &mut Vec<PlannerAction>,
    ) -> bool {
        let Some((m, t0)) = &self.current else {
            return true;
        };
        let t = now - t0;
        actions.push(PlannerAction::Control(ControlCommand::Follow(
            m.point(t, now),
        )));
        t >= m.duration() + settle
    }

    /// [`Self::stream`] for a set-down ([`Move::set_down`]), over as soon as the object
    /// stands on the table ([`Move::touched_down`] with the measured TCP height `tcp_z`),
    /// else like [`Self::stream`]. The move itself goes on (the release streams it): as
    /// the fingers open, the hand follows it down the last few mm and pushes an object
    /// that touched down tilted flat, instead of leaving it leaning on a finger.
    pub(crate) fn stream_set_down(
        &mut self,
        now: f64,
        settle: f64,
        tcp_z: f64,
        actions: &mut Vec<PlannerAction>,
    ) -> bool {
        let touched = self
            .current
            .as_ref()
            .is_some_and(|(m, t0)| m.touched_down(now - t0, tcp_z));
        self.stream(now, settle, actions) || touched
    }
}

/// The static plan for one object of class orange or bottle.
#[derive(Debug)]
pub struct PickPlace {
    tasks: TasksConfig,
    class: ObjectClass,
    pick: NamedDmp,
    place_dmp: NamedDmp,
    place: Vector3<f64>,
    workspace: ([f64; 3], [f64; 3]),
    steps: StepLog<Step>,
    runner: MoveRunner,
    pose: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    home: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    /// Where the arm is (the loop's last published pose).
    arm: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    object: Option<Vector3<f64>>,
    /// The TCP's grasp position minus the object's centre (the bowl's rim offset; zero
    /// for the others): the TCP releases at `place + hold`.
    hold: Vector3<f64>,
    detections: u32,
    last_detection_t: f64,
    /// The estimates averaged into `object` so far: their sum and count.
    refine: (Vector3<f64>, u32),
    /// Added to the grasp point after a blocked move in (`Step::Regrasp`).
    correction: Vector3<f64>,
    /// Re-grasps so far.
    regrasps: u32,
    /// When the current move ended (waiting for the arm to come to rest).
    move_done_at: Option<f64>,
    gripper_commanded: bool,
}

impl PickPlace {
    /// The plan for `class`, placing at `place` (object centre, m), with the demos of
    /// `[tasks]`; `workspace` is the safety layer's target box (every move is checked).
    pub fn new(
        tasks: &TasksConfig,
        motion: &crate::motion::MotionConfig,
        class: ObjectClass,
        place: Vector3<f64>,
        workspace: ([f64; 3], [f64; 3]),
    ) -> Result<Self, PlanError> {
        let (pick, place_dmp) = NamedDmp::for_class(class, tasks, motion)?;
        Ok(PickPlace {
            tasks: tasks.clone(),
            class,
            pick,
            place_dmp,
            place,
            workspace,
            steps: StepLog::new(Step::WaitObject),
            runner: MoveRunner::default(),
            pose: None,
            home: None,
            arm: None,
            object: None,
            hold: Vector3::zeros(),
            detections: 0,
            last_detection_t: f64::NEG_INFINITY,
            refine: (Vector3::zeros(), 0),
            correction: Vector3::zeros(),
            regrasps: 0,
            move_done_at: None,
            gripper_commanded: false,
        })
    }

    /// The steps done so far with their timing.
    pub fn log(&self) -> &[StepRecord] {
        self.steps.records()
    }

    fn segment(&self, to: Vector3<f64>, q: UnitQuaternion<f64>) -> Move {
        self.segment_at(to, q, self.tasks.segment_speed)
    }

    /// [`Self::segment`] at peak speed `speed` (m/s).
    fn segment_at(&self, to: Vector3<f64>, q: UnitQuaternion<f64>, speed: f64) -> Move {
        let from = self.pose.unwrap_or((to, q));
        Move::Segment(self.tasks.segment(from, (to, q), speed))
    }

    fn enter(&mut self, step: Step, now: f64) {
        if self.steps.step != Step::WaitObject || step != Step::WaitObject {
            self.steps.enter(step, now);
        } else {
            self.steps.restart(step, now);
        }
        self.gripper_commanded = false;
        self.move_done_at = None;
    }

    /// Gives up: the arm rises `hover_m` from where it is (out of the object's way,
    /// toward free space above the table) and the hand opens, so nothing stays gripped
    /// or pressed against the table.
    fn abort(&mut self, now: f64, why: String, actions: &mut Vec<PlannerAction>) -> TaskStatus {
        tracing::debug!(reason = %why, "task aborted");
        if let Some(arm) = self.arm {
            actions.push(retreat_upward(arm, self.tasks.hover_m, self.workspace.1[2]));
        }
        actions.push(PlannerAction::OpenGripper);
        self.steps.set_abort_reason(&why);
        self.enter(Step::Aborted, now);
        TaskStatus::Aborted(why)
    }

    /// Starts move `m` from the current pose, after checking it stays in the workspace.
    fn go(&mut self, m: Move, now: f64) -> Result<(), String> {
        if !m.inside(&self.workspace.0, &self.workspace.1) {
            return Err(format!(
                "step `{}` would leave the workspace box",
                self.steps.step.name()
            ));
        }
        self.pose = Some(m.end());
        self.runner.start(m, now);
        Ok(())
    }

    fn plan_step(&mut self, now: f64) -> Result<(), String> {
        let (p, q) = self.pose.ok_or("no pose")?;
        let centre = self.object.ok_or("no object")?;
        // The bowl is taken by its rim (`grasp_point`); the others at their centre.
        let obj = centre + grasp_offset(self.class, &q, &centre);
        let grasp = obj + self.correction;
        let side = self.class == ObjectClass::Bottle;
        let back = if side {
            self.tasks.side_standoff_m
        } else {
            self.tasks.hover_m
        };
        let m = match self.steps.step {
            Step::MoveX => self.segment(Vector3::new(obj.x, p.y, p.z), q),
            Step::PickOrientation => {
                let t = self
                    .pick
                    .rollout_from(Pose::new(p, q))
                    .map_err(|e| e.to_string())?;
                Move::Trajectory(Box::new(t))
            }
            Step::Approach => {
                let [ax, ay] = self.tasks.top_closing_axis;
                let (at, grasp) = if side {
                    // Fingers closing horizontally (`grasp_point::grasp_orientation`), to
                    // above the side standoff at the height the hand is at: the pick demo
                    // ends over the table region the bottle stands in, and a straight line
                    // from there down to the standoff sweeps the hand through the bottle's
                    // top when it stands near the robot (bottles knocked over in the
                    // approach, `graspd sim --scenario static --objects bottle --trials 60
                    // --seed 1 --trace DIR`). `Step::Descend` then goes straight down.
                    let at = Vector3::new(obj.x, obj.y - self.tasks.side_standoff_m, p.z);
                    (at, grasp_orientation(&q))
                } else {
                    // Fingers closing along the best-localized direction.
                    let at = Vector3::new(obj.x, obj.y, obj.z + self.tasks.hover_m);
                    (at, top_grasp_orientation(&q, &Vector3::new(ax, ay, 0.0)))
                };
                self.segment(at, grasp)
            }
            Step::Descend => {
                let at = Vector3::new(obj.x, obj.y - self.tasks.side_standoff_m, obj.z);
                self.segment(at, q)
            }
            Step::MoveIn => {
                // The hold is the nominal grasp offset: the closing fingers centre the
                // object between them whatever the correction.
                self.hold = obj - centre;
                if side {
                    self.segment(grasp, q)
                } else {
                    self.segment_at(grasp, q, self.tasks.descent_speed)
                }
            }
            // Blocked on the way in: back out along the approach from where the arm is,
            // to come in again re-centred where the object pushed the hand.
            Step::Regrasp => {
                let (arm, _) = self.arm.ok_or("no arm pose")?;
                let again = recentred(&grasp, &arm, &(q * Vector3::y()));
                tracing::debug!(
                    short_m = (grasp - arm).norm(),
                    shift_m = (again - grasp).norm(),
                    "the hand is blocked on its way in: backing out to re-centre"
                );
                self.correction += again - grasp;
                self.pose = Some((arm, q));
                self.segment(again - (q * Vector3::z()) * back, q)
            }
            Step::Lift => self.segment(p + Vector3::new(0.0, 0.0, self.tasks.lift_m), q),
            Step::Carry => {
                // Start the place DMP where it ends at the place location.
                let start = self.place + self.hold - self.place_dmp.displacement();
                self.segment(Vector3::new(start.x, start.y, start.z.max(p.z)), q)
            }
            Step::PlaceOrientation => {
                let t = self
                    .place_dmp
                    .rollout_from(Pose::new(p, q))
                    .map_err(|e| e.to_string())?;
                Move::Trajectory(Box::new(t))
            }
            // The DMP ends at the place location or above it (it starts no lower than the
            // lift): put the object down there.
            Step::Lower => self.segment(self.place + self.hold, q),
            // Back out of the open hand along the approach (up from the orange, back from
            // the bottle's side) before the return: the straight line to the start pose
            // drags the open fingers across the object just put down (bottles knocked over
            // after their release in the same run).
            Step::Retreat => self.segment(p - (q * Vector3::z()) * back, q),
            Step::Return => {
                let (hp, hq) = self.home.ok_or("no home pose")?;
                self.segment(hp, hq)
            }
            _ => return Ok(()),
        };
        self.go(m, now)
    }

    fn next_after(&self, step: Step) -> Step {
        match step {
            Step::WaitObject => Step::MoveX,
            Step::MoveX => Step::PickOrientation,
            Step::PickOrientation => Step::Approach,
            Step::Approach if self.class == ObjectClass::Bottle => Step::Descend,
            Step::Approach | Step::Descend | Step::Regrasp => Step::MoveIn,
            Step::MoveIn => Step::Grasp,
            Step::Grasp => Step::Lift,
            Step::Lift => Step::Carry,
            Step::Carry => Step::PlaceOrientation,
            Step::PlaceOrientation => Step::Lower,
            Step::Lower => Step::Release,
            Step::Release => Step::Retreat,
            Step::Retreat => Step::Return,
            Step::Return | Step::Done => Step::Done,
            Step::Aborted => Step::Aborted,
        }
    }

    /// True once the arm may be judged at the end of the current move: at once, except at
    /// the end of a move in, when the arm has come to rest ([`STILL_RAD_S`]) or waited
    /// [`STILL_WAIT_S`] for it.
    fn at_rest(&mut self, input: &PlannerInput, now: f64) -> bool {
        if self.steps.step != Step::MoveIn {
            return true;
        }
        let since = *self.move_done_at.get_or_insert(now);
        input.loop_stats.dq.iter().all(|v| v.abs() < STILL_RAD_S) || now - since >= STILL_WAIT_S
    }

    /// True when the move in ended blocked (`[tasks] blocked_m`) and a re-grasp is left.
    fn regrasp_due(&self) -> bool {
        let (Some((target, q)), Some((arm, _))) = (self.pose, self.arm) else {
            return false;
        };
        self.steps.step == Step::MoveIn
            && self.regrasps < self.tasks.regrasp_tries
            && blocked(&target, &arm, &(q * Vector3::z()), self.tasks.blocked_m)
    }

    fn advance(&mut self, now: f64) -> Result<(), String> {
        let next = if self.regrasp_due() {
            self.regrasps += 1;
            Step::Regrasp
        } else {
            self.next_after(self.steps.step)
        };
        self.enter(next, now);
        self.plan_step(now)
    }
}

impl TaskPlanner for PickPlace {
    fn current_motion(&self) -> Option<CurrentMotion<'_>> {
        self.runner.current()
    }

    fn step(&mut self, input: &PlannerInput, actions: &mut Vec<PlannerAction>) -> TaskStatus {
        let now = input.now_s;
        if input.loop_stats.ticks > 0 {
            self.arm = Some(input.loop_stats.pose());
        }
        if self.home.is_none() && input.loop_stats.ticks > 0 {
            let pose = input.loop_stats.pose();
            self.home = Some(pose);
            self.pose = Some(pose);
        }
        // While the arm is out of the cameras' way, refine the object's position: the mean
        // of every fresh estimate since the plan started (see `Step::refines`).
        if self.steps.step.refines()
            && let Some(track) = input
                .object
                .filter(|t| t.class == self.class && t.age(now) <= self.tasks.stale_s)
            && track.t > self.last_detection_t
        {
            self.last_detection_t = track.t;
            self.refine.0 += track.position;
            self.refine.1 += 1;
            self.object = Some(self.refine.0 / f64::from(self.refine.1));
        }
        match self.steps.step {
            Step::Done => return TaskStatus::Done,
            Step::Aborted => return TaskStatus::Aborted(self.steps.abort_reason().to_string()),
            Step::WaitObject => {
                let Some(track) = input.object.filter(|t| t.class == self.class) else {
                    return TaskStatus::Waiting;
                };
                if track.t > self.last_detection_t {
                    self.last_detection_t = track.t;
                    self.detections += 1;
                }
                if self.detections < self.tasks.min_detections
                    || track.age(now) > self.tasks.stale_s
                    || self.home.is_none()
                {
                    return TaskStatus::Waiting;
                }
                self.object = Some(track.position);
                self.refine = (track.position, 1);
                if let Err(e) = self.advance(now) {
                    return self.abort(now, e, actions);
                }
            }
            Step::Grasp => {
                if !self.gripper_commanded {
                    actions.push(PlannerAction::CloseGripper);
                    self.gripper_commanded = true;
                }
                self.runner.stream(now, 0.0, actions);
                if input.gripper.moving && now - self.steps.since > self.tasks.hand_timeout_s {
                    return self.abort(
                        now,
                        closing_stuck(self.class, self.tasks.hand_timeout_s, &input.gripper),
                        actions,
                    );
                }
                // Closed: the fingers stopped, on the object (holding) or not (fully closed,
                // or stopped on something else, e.g. a pad resting on the object's top: then
                // the hand never reports holding and the plan would wait until the trial's
                // time ran out).
                if now - self.steps.since > 0.05 && !input.gripper.moving {
                    if !input.gripper.holding {
                        return self.abort(
                            now,
                            format!(
                                "the hand closed without the {} (stopped at {:.0} % of its stroke)",
                                self.class.name(),
                                100.0 * input.gripper.opening
                            ),
                            actions,
                        );
                    }
                    if let Err(e) = self.advance(now) {
                        return self.abort(now, e, actions);
                    }
                }
            }
            Step::Release => {
                if !self.gripper_commanded {
                    actions.push(PlannerAction::OpenGripper);
                    self.gripper_commanded = true;
                }
                self.runner.stream(now, 0.0, actions);
                if now - self.steps.since > self.tasks.hand_timeout_s {
                    return self.abort(
                        now,
                        opening_stuck(self.tasks.hand_timeout_s, &input.gripper),
                        actions,
                    );
                }
                if now - self.steps.since > 0.05
                    && !input.gripper.moving
                    && input.gripper.opening >= 1.0
                    && let Err(e) = self.advance(now)
                {
                    return self.abort(now, e, actions);
                }
            }
            _ => {
                if self.runner.stream(now, self.tasks.settle_s, actions)
                    && self.at_rest(input, now)
                    && let Err(e) = self.advance(now)
                {
                    return self.abort(now, e, actions);
                }
            }
        }
        match self.steps.step {
            Step::Done => TaskStatus::Done,
            Step::Aborted => TaskStatus::Aborted(self.steps.abort_reason().to_string()),
            s => TaskStatus::Running(s.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{LoopStats, TrajectoryPoint};
    use crate::gripper::GripperState;
    use crate::plan::task::ObjectTrack;

    const DT: f64 = 0.005;
    const FRAME_S: f64 = 1.0 / 30.0;
    /// The start pose of the shipped demos (Franka's ready posture's TCP).
    const HOME: [f64; 3] = [0.306_89, 0.0, 0.486_88];

    /// A hand that closes in `motion_s.0` (0.3 s) to `closed` (fraction of the stroke),
    /// holding or not, and opens in `motion_s.1` (0.3 s).
    struct Hand {
        state: GripperState,
        until: f64,
        target: f64,
        closed: (f64, bool),
        motion_s: (f64, f64),
    }

    impl Hand {
        fn act(&mut self, a: &PlannerAction, now: f64) {
            match a {
                PlannerAction::CloseGripper => {
                    self.state.moving = true;
                    self.until = now + self.motion_s.0;
                    self.target = self.closed.0;
                }
                PlannerAction::OpenGripper => {
                    self.state = GripperState {
                        opening: self.state.opening,
                        moving: true,
                        holding: false,
                    };
                    self.until = now + self.motion_s.1;
                    self.target = 1.0;
                }
                PlannerAction::Control(_) => {}
            }
        }

        fn tick(&mut self, now: f64) {
            if self.state.moving && now >= self.until {
                self.state.moving = false;
                self.state.opening = self.target;
                self.state.holding = self.target < 1.0 && self.closed.1;
            }
        }
    }

    /// What a run commanded: the step and the point, every planner step.
    type Commands = Vec<(Step, TrajectoryPoint)>;

    /// Steps `plan` every 5 ms for up to `max_s` with a loop that is exactly where it was
    /// commanded, `track(now, step)` as the newest estimate (new each camera frame), and
    /// a hand that closes to `closed`; stops at the first status `stop` accepts.
    fn run(
        plan: &mut PickPlace,
        track: impl Fn(f64, Step) -> Vector3<f64>,
        closed: (f64, bool),
        max_s: f64,
        stop: impl Fn(&TaskStatus) -> bool,
    ) -> (TaskStatus, Commands) {
        run_with_arm(plan, track, |_, c| c, closed, max_s, stop)
    }

    /// [`run`] with the arm measured at `arm(step, commanded position)`.
    fn run_with_arm(
        plan: &mut PickPlace,
        track: impl Fn(f64, Step) -> Vector3<f64>,
        arm: impl Fn(Step, Vector3<f64>) -> Vector3<f64>,
        closed: (f64, bool),
        max_s: f64,
        stop: impl Fn(&TaskStatus) -> bool,
    ) -> (TaskStatus, Commands) {
        run_with_hand(plan, track, arm, closed, (0.3, 0.3), max_s, stop)
    }

    /// [`run_with_arm`] with a hand that closes in `motion_s.0` and opens in `motion_s.1`.
    fn run_with_hand(
        plan: &mut PickPlace,
        track: impl Fn(f64, Step) -> Vector3<f64>,
        arm: impl Fn(Step, Vector3<f64>) -> Vector3<f64>,
        closed: (f64, bool),
        motion_s: (f64, f64),
        max_s: f64,
        stop: impl Fn(&TaskStatus) -> bool,
    ) -> (TaskStatus, Commands) {
        let class = plan.class;
        let mut pose = (
            Vector3::from(HOME),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.0, 1.0, 0.0, 0.0)),
        );
        let mut hand = Hand {
            state: GripperState {
                opening: 1.0,
                moving: false,
                holding: false,
            },
            until: 0.0,
            target: 1.0,
            closed,
            motion_s,
        };
        let mut commands = Vec::new();
        let mut actions = Vec::new();
        let mut status = TaskStatus::Waiting;
        let mut now = 0.0;
        while now < max_s {
            hand.tick(now);
            let frame_t = (now / FRAME_S).floor() * FRAME_S;
            let q = pose.1.coords;
            let input = PlannerInput {
                now_s: now,
                loop_stats: LoopStats {
                    ticks: 1,
                    position: arm(plan.steps.step, pose.0).into(),
                    orientation: [q.x, q.y, q.z, q.w],
                    ..LoopStats::default()
                },
                gripper: hand.state,
                object: Some(ObjectTrack {
                    class,
                    t: frame_t,
                    position: track(frame_t, plan.steps.step),
                    velocity: Vector3::zeros(),
                    acceleration: Vector3::zeros(),
                }),
            };
            actions.clear();
            status = plan.step(&input, &mut actions);
            for a in &actions {
                hand.act(a, now);
                if let PlannerAction::Control(ControlCommand::Follow(p)) = a {
                    pose = (p.target.position, p.target.orientation);
                    commands.push((plan.steps.step, *p));
                }
            }
            if stop(&status) {
                break;
            }
            now += DT;
        }
        (status, commands)
    }

    fn plan(class: ObjectClass) -> PickPlace {
        PickPlace::new(
            &TasksConfig::default(),
            &crate::motion::MotionConfig::default(),
            class,
            Vector3::new(0.40, -0.35, 0.0475),
            ([-0.2, -0.8, 0.0], [0.9, 0.8, 1.0]),
        )
        .expect("the shipped demos load")
    }

    fn last_of(commands: &Commands, step: Step) -> TrajectoryPoint {
        commands
            .iter()
            .rev()
            .find(|(s, _)| *s == step)
            .map(|(_, p)| *p)
            .unwrap_or_else(|| panic!("no command in step {step:?}"))
    }

    #[test]
    fn the_orange_is_grasped_at_the_mean_estimate_from_before_the_approach_along_x() {
        let orange = Vector3::new(0.6, 0.2, 0.0375);
        // ±3 mm of frame-to-frame noise while both cameras see it; once the approach
        // starts the hand covers it in the top camera and the estimate drifts in y.
        let track = |t: f64, step: Step| {
            let k = (t / FRAME_S).round() as i64;
            let noise = if k % 2 == 0 { 0.003 } else { -0.003 };
            let drift = if matches!(step, Step::WaitObject | Step::MoveX | Step::PickOrientation) {
                0.0
            } else {
                0.02
            };
            orange + Vector3::new(noise, noise + drift, -noise)
        };
        let mut p = plan(ObjectClass::Orange);
        let (_, commands) = run(&mut p, track, (0.93, true), 30.0, |s| {
            *s == TaskStatus::Running(Step::Grasp.name())
        });
        let at = last_of(&commands, Step::MoveIn).target;
        assert!((at.position - orange).norm() < 0.002, "{}", at.position);
        let closing = at.orientation * Vector3::y();
        assert!(closing.x.abs() > 0.999, "the fingers close along {closing}");
    }

    #[test]
    fn fingers_that_stop_without_holding_end_the_plan_at_once() {
        let orange = Vector3::new(0.6, 0.2, 0.0375);
        let mut p = plan(ObjectClass::Orange);
        // A pad resting on the orange's top: the fingers stop at 60 % and hold nothing.
        let (status, commands) = run(
            &mut p,
            |_, _| orange,
            (0.6, false),
            30.0,
            |s| matches!(s, TaskStatus::Aborted(_) | TaskStatus::Done),
        );
        let TaskStatus::Aborted(why) = status else {
            panic!("the plan did not give up: {status:?}");
        };
        assert!(why.contains("60 %") && why.contains("orange"), "{why}");
        // It gave up right after the close, not after a time-out.
        let grasp_start = commands.iter().find(|(s, _)| *s == Step::Grasp).unwrap().1;
        assert!(p.log().last().unwrap().end_s - grasp_start.time_s < 0.5);
    }

    #[test]
    fn a_hand_that_never_finishes_closing_or_opening_ends_the_plan_after_the_timeout() {
        let orange = Vector3::new(0.6, 0.2, 0.0375);
        let timeout = TasksConfig::default().hand_timeout_s;
        let ended = |s: &TaskStatus| matches!(s, TaskStatus::Aborted(_) | TaskStatus::Done);
        // The plan's abort reason with a hand that closes and opens in `motion_s`, after
        // checking it gave up `hand_timeout_s` into `step`.
        let stuck_in = |step: Step, motion_s: (f64, f64), max_s: f64| -> String {
            let mut p = plan(ObjectClass::Orange);
            let (status, commands) = run_with_hand(
                &mut p,
                |_, _| orange,
                |_, c| c,
                (0.82, true),
                motion_s,
                max_s,
                ended,
            );
            let TaskStatus::Aborted(why) = status else {
                panic!("the plan waited for the hand: {status:?}");
            };
            let start = commands.iter().find(|(s, _)| *s == step).unwrap().1;
            let waited = p.log().last().unwrap().end_s - start.time_s;
            assert!(
                waited > timeout && waited < timeout + 0.1,
                "aborted after {waited} s"
            );
            why
        };
        // Closing: the hand reports moving for a minute (fingers squeezing a creeping
        // object whose stop the hand never detects).
        let why = stuck_in(Step::Grasp, (60.0, 0.3), 40.0);
        assert!(
            why.contains("did not finish closing") && why.contains("orange"),
            "{why}"
        );
        // Opening at the place: the same.
        let why = stuck_in(Step::Release, (0.3, 60.0), 60.0);
        assert!(
            why.contains("did not finish opening") && why.contains("still moving"),
            "{why}"
        );
        // A hand that takes 0.3 s either way: the plan ends done, the timeout never fires.
        let mut p = plan(ObjectClass::Orange);
        let (status, _) = run(&mut p, |_, _| orange, (0.82, true), 60.0, ended);
        assert_eq!(status, TaskStatus::Done);
    }

    #[test]
    fn the_bottle_near_the_robot_is_approached_from_above_its_standoff() {
        let bottle = Vector3::new(0.55, 0.11, 0.1);
        let mut p = plan(ObjectClass::Bottle);
        let (_, commands) = run(
            &mut p,
            |_, _| bottle,
            (0.8, true),
            30.0,
            |s| *s == TaskStatus::Running(Step::Grasp.name()),
        );
        let standoff_y = bottle.y - TasksConfig::default().side_standoff_m;
        let top = bottle.z + 0.1;
        // Until the move in, the hand (reaching 0.15 m about the TCP) stays short of the
        // standoff or well above the bottle's top.
        for (step, c) in &commands {
            if *step == Step::MoveIn {
                break;
            }
            let at = c.target.position;
            assert!(
                at.y <= standoff_y + 1e-3 || at.z >= top + 0.15,
                "{step:?} sweeps the hand through the bottle at {at}"
            );
        }
        let at = last_of(&commands, Step::MoveIn).target.position;
        assert!((at - bottle).norm() < 1e-6, "{at}");
    }

    #[test]
    fn after_the_release_the_hand_backs_out_along_its_approach() {
        for (class, object, back) in [
            (ObjectClass::Orange, Vector3::new(0.6, 0.2, 0.0375), 0.10),
            (ObjectClass::Bottle, Vector3::new(0.55, 0.2, 0.1), 0.12),
        ] {
            let mut p = plan(class);
            let (status, commands) = run(
                &mut p,
                |_, _| object,
                (0.9, true),
                40.0,
                |s| *s == TaskStatus::Done,
            );
            assert_eq!(status, TaskStatus::Done, "{class:?}");
            let release = last_of(&commands, Step::Release).target;
            let approach = release.orientation * Vector3::z();
            // Every point until the hand is `back` away lies on the line back along the
            // approach.
            for (_, c) in commands.iter().skip_while(|(s, _)| *s != Step::Release) {
                let d = c.target.position - release.position;
                if d.norm() > back - 1e-6 {
                    break;
                }
                let off_line = (d + approach * d.dot(&-approach)).norm();
                assert!(
                    d.dot(&approach) <= 1e-9 && off_line < 1e-6,
                    "{class:?}: the hand leaves the object sideways ({d})"
                );
            }
        }
    }

    #[test]
    fn a_hand_blocked_on_the_orange_backs_out_and_comes_in_recentred() {
        let orange = Vector3::new(0.6, 0.2, 0.0375);
        // The estimate is 6 mm off along the closing axis (x): on the first way in a
        // finger lands on the orange's top, the hand stops 16 mm high, pushed +9 mm
        // (rolling the orange along).
        let estimate = orange - Vector3::new(0.006, 0.0, 0.0);
        let regrasped = std::cell::Cell::new(false);
        let arm = |step: Step, c: Vector3<f64>| {
            if step == Step::Regrasp {
                regrasped.set(true);
            }
            if step == Step::MoveIn && !regrasped.get() && c.z < orange.z + 0.016 {
                Vector3::new(c.x + 0.009, c.y, orange.z + 0.016)
            } else {
                c
            }
        };
        for (tries, regrasps) in [(2, 1), (0, 0)] {
            regrasped.set(false);
            let tasks = TasksConfig {
                regrasp_tries: tries,
                ..TasksConfig::default()
            };
            let mut p = PickPlace::new(
                &tasks,
                &crate::motion::MotionConfig::default(),
                ObjectClass::Orange,
                Vector3::new(0.40, -0.35, 0.0475),
                ([-0.2, -0.8, 0.0], [0.9, 0.8, 1.0]),
            )
            .unwrap();
            let (status, commands) = run_with_arm(
                &mut p,
                |_, _| estimate,
                arm,
                (0.93, true),
                30.0,
                |s| *s == TaskStatus::Running(Step::Grasp.name()),
            );
            assert_eq!(status, TaskStatus::Running(Step::Grasp.name()));
            assert_eq!(p.regrasps, regrasps);
            let at = last_of(&commands, Step::MoveIn).target.position;
            if tries == 0 {
                // The old plan: it closes where it was blocked.
                assert!((at - estimate).norm() < 1e-9, "{at}");
            } else {
                // In again 3 mm beyond where the orange pushed the hand (it rolled with
                // the hand, its centre now there).
                assert!(
                    (at - (estimate + Vector3::new(0.012, 0.0, 0.0))).norm() < 1e-5,
                    "{at}"
                );
                // Out along the approach, up above the new grasp point (the demo ends
                // within 0.01° of straight down).
                let out = last_of(&commands, Step::Regrasp).target.position;
                assert!(
                    (out - (at + Vector3::new(0.0, 0.0, 0.1))).norm() < 1e-4,
                    "{out}"
                );
            }
        }
    }
}
