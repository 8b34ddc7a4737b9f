//! The static pick-and-place plan of paper A §4.2 (SPEC §7), one object:
//!
//! 1. move the hand to the object's X only;
//! 2. turn it to the pick-up orientation (difference-based DMP of the class's pick demo);
//! 3. move to the object's Y and Z (top approach: above it, then down; side approach:
//!    level with it, short of it, then in along +y);
//! 4. close the hand;
//! 5. lift, carry to above the place location;
//! 6. turn to the place orientation (the place demo's DMP, started so that it ends at
//!    the place location, or above it), lower the object onto the place location (its
//!    centre when it stands on the table, `[world.place]`) and open the hand;
//! 7. return to the start pose.
//!
//! Point-to-point moves are minimum-jerk segments ([`super::segment`]); every motion
//! is streamed to the loop as pose + twist + acceleration points. Each step is logged
//! (`tracing`, debug level) with its timing and kept in [`PickPlace::log`].

use nalgebra::{UnitQuaternion, Vector3};

use super::TasksConfig;
use super::grasp_point::{grasp_offset, grasp_orientation};
use super::moves::{Move, NamedDmp, PlanError};
use super::segment::Segment;
use super::task::{PlannerAction, PlannerInput, TaskPlanner, TaskStatus, retreat_upward};
use crate::control::ControlCommand;
use crate::motion::Pose;
use crate::object::ObjectClass;

/// A step's record.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// Step name.
    pub name: &'static str,
    /// Robot time it started (s).
    pub start_s: f64,
    /// Robot time it ended (s).
    pub end_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    WaitObject,
    MoveX,
    PickOrientation,
    Approach,
    MoveIn,
    Grasp,
    Lift,
    Carry,
    PlaceOrientation,
    Lower,
    Release,
    Return,
    Done,
    Aborted,
}

impl Step {
    fn name(self) -> &'static str {
        match self {
            Step::WaitObject => "wait for object",
            Step::MoveX => "1 move to object X",
            Step::PickOrientation => "2 pick orientation (DMP)",
            Step::Approach => "3a approach",
            Step::MoveIn => "3b move to object Y, Z",
            Step::Grasp => "4 grasp",
            Step::Lift => "5a lift",
            Step::Carry => "5b carry to place",
            Step::PlaceOrientation => "6a place orientation (DMP)",
            Step::Lower => "6b lower to place",
            Step::Release => "6c release",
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
}

impl MoveRunner {
    pub(crate) fn start(&mut self, m: Move, now: f64) {
        self.current = Some((m, now));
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
    step: Step,
    step_start: f64,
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
    abort_reason: String,
    log: Vec<StepRecord>,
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
            step: Step::WaitObject,
            step_start: 0.0,
            runner: MoveRunner::default(),
            pose: None,
            home: None,
            arm: None,
            object: None,
            hold: Vector3::zeros(),
            detections: 0,
            last_detection_t: f64::NEG_INFINITY,
            abort_reason: String::new(),
            log: Vec::new(),
            gripper_commanded: false,
        })
    }

    /// The steps done so far with their timing.
    pub fn log(&self) -> &[StepRecord] {
        &self.log
    }

    fn segment(&self, to: Vector3<f64>, q: UnitQuaternion<f64>) -> Move {
        let (p0, q0) = self.pose.unwrap_or((to, q));
        let t = &self.tasks;
        Move::Segment(Segment::new(
            p0,
            q0,
            to,
            q,
            t.segment_speed,
            t.segment_angular_speed,
            t.min_segment_s,
        ))
    }

    fn enter(&mut self, step: Step, now: f64) {
        if self.step != Step::WaitObject || step != Step::WaitObject {
            self.log.push(StepRecord {
                name: self.step.name(),
                start_s: self.step_start,
                end_s: now,
            });
            tracing::debug!(
                step = self.step.name(),
                took_s = now - self.step_start,
                "step done"
            );
        }
        self.step = step;
        self.step_start = now;
        self.gripper_commanded = false;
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
        self.abort_reason = why.clone();
        self.enter(Step::Aborted, now);
        TaskStatus::Aborted(why)
    }

    /// Starts move `m` from the current pose, after checking it stays in the workspace.
    fn go(&mut self, m: Move, now: f64) -> Result<(), String> {
        if !m.inside(&self.workspace.0, &self.workspace.1) {
            return Err(format!(
                "step `{}` would leave the workspace box",
                self.step.name()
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
        let side = self.class == ObjectClass::Bottle;
        let m = match self.step {
            Step::MoveX => self.segment(Vector3::new(obj.x, p.y, p.z), q),
            Step::PickOrientation => {
                let t = self
                    .pick
                    .rollout_from(Pose::new(p, q))
                    .map_err(|e| e.to_string())?;
                Move::Trajectory(Box::new(t))
            }
            Step::Approach => {
                let at = if side {
                    Vector3::new(obj.x, obj.y - self.tasks.side_standoff_m, obj.z)
                } else {
                    Vector3::new(obj.x, obj.y, obj.z + self.tasks.hover_m)
                };
                // Fingers closing horizontally (`grasp_point::grasp_orientation`).
                self.segment(at, grasp_orientation(&q))
            }
            Step::MoveIn => {
                self.hold = obj - centre;
                self.segment(obj, q)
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
            Step::Return => {
                let (hp, hq) = self.home.ok_or("no home pose")?;
                self.segment(hp, hq)
            }
            _ => return Ok(()),
        };
        self.go(m, now)
    }

    fn next_after(step: Step) -> Step {
        match step {
            Step::WaitObject => Step::MoveX,
            Step::MoveX => Step::PickOrientation,
            Step::PickOrientation => Step::Approach,
            Step::Approach => Step::MoveIn,
            Step::MoveIn => Step::Grasp,
            Step::Grasp => Step::Lift,
            Step::Lift => Step::Carry,
            Step::Carry => Step::PlaceOrientation,
            Step::PlaceOrientation => Step::Lower,
            Step::Lower => Step::Release,
            Step::Release => Step::Return,
            Step::Return | Step::Done => Step::Done,
            Step::Aborted => Step::Aborted,
        }
    }

    fn advance(&mut self, now: f64) -> Result<(), String> {
        let next = Self::next_after(self.step);
        self.enter(next, now);
        self.plan_step(now)
    }
}

impl TaskPlanner for PickPlace {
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
        // Until the hand moves in, keep refining the object's position from fresh estimates
        // (the filter averages more detections the longer the arm travels).
        if matches!(
            self.step,
            Step::MoveX | Step::PickOrientation | Step::Approach
        ) && let Some(track) = input
            .object
            .filter(|t| t.class == self.class && t.age(now) <= self.tasks.stale_s)
        {
            self.object = Some(track.position);
        }
        match self.step {
            Step::Done => return TaskStatus::Done,
            Step::Aborted => return TaskStatus::Aborted(self.abort_reason.clone()),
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
                // Closed: stopped on the object (holding) or fully closed.
                if now - self.step_start > 0.05
                    && !input.gripper.moving
                    && (input.gripper.holding || input.gripper.opening <= 0.0)
                {
                    if !input.gripper.holding {
                        return self.abort(
                            now,
                            format!("the hand closed without the {}", self.class.name()),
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
                if now - self.step_start > 0.05
                    && !input.gripper.moving
                    && input.gripper.opening >= 1.0
                    && let Err(e) = self.advance(now)
                {
                    return self.abort(now, e, actions);
                }
            }
            _ => {
                if self.runner.stream(now, self.tasks.settle_s, actions)
                    && let Err(e) = self.advance(now)
                {
                    return self.abort(now, e, actions);
                }
            }
        }
        match self.step {
            Step::Done => TaskStatus::Done,
            Step::Aborted => TaskStatus::Aborted(self.abort_reason.clone()),
            s => TaskStatus::Running(s.name()),
        }
    }
}
