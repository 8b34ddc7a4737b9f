//! Running the task plans one object after the other.
//!
//! The plans of [`crate::plan`] ([`PickPlace`], paper A's seven steps; [`ConveyorGrasp`],
//! paper B's meeting point) each pick and place one object of one class. The
//! [`TaskSequencer`] starts a plan for the class of the first fresh object it is handed,
//! steps it until it is done or aborted, then re-arms: after an abort it brings the arm
//! back to the pose it had when the sequencer started (a minimum-jerk segment,
//! [`Segment`], at `[tasks]` segment speeds) so the next plan starts from where the plans
//! expect the arm; it opens the hand if it is not open, and starts the next plan once the
//! finished object is gone from view (no object handed over, e.g. the placed object was
//! taken away), at once for an object more than `NEW_OBJECT_M` from where the finished
//! one was last seen, or after `REARM_S` seconds (a retry on the same object after an abort).

use nalgebra::{UnitQuaternion, Vector3};

use super::segment::Segment;
use super::task::{PlannerAction, PlannerInput, TaskPlanner, TaskStatus};
use crate::control::ControlCommand;
use crate::object::ObjectClass;

/// Wait after a finished plan before the same object may be tried again (s).
pub const REARM_S: f64 = 3.0;

/// An object this far (m) from where the finished plan's object was last seen is another one.
pub const NEW_OBJECT_M: f64 = 0.1;

/// Builds the plan for one object of a class; `Err` says why there is none.
pub type PlanFactory = Box<dyn FnMut(ObjectClass) -> Result<Box<dyn TaskPlanner>, String> + Send>;

/// Peak speeds of the return to the start pose after an abort.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnSpeeds {
    /// Peak speed (m/s).
    pub v_max: f64,
    /// Peak angular speed (rad/s).
    pub w_max: f64,
    /// Shortest segment (s).
    pub min_s: f64,
}

/// Distance (m) from the start pose beyond which the arm is brought back after an abort.
const RETURN_BEYOND_M: f64 = 0.02;

/// After an abort below the start pose, the arm first rises this much (m, at most to the
/// start pose's height) before it moves across: a straight line from a grasp pose back to
/// the start could sweep the hand through the object it just missed.
pub const RETURN_RISE_M: f64 = 0.1;

/// One plan after the other (see the module doc).
pub struct TaskSequencer {
    make: PlanFactory,
    speeds: ReturnSpeeds,
    current: Option<Box<dyn TaskPlanner>>,
    finished_at: Option<f64>,
    refused: [bool; 3],
    home: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    /// The return after an abort: the segment being streamed and its start time, then
    /// the one after it.
    returning: Option<(Segment, f64)>,
    return_next: Option<Segment>,
    last_seen: Option<Vector3<f64>>,
}

impl TaskSequencer {
    /// Plans made by `make`; after an abort the arm returns at `speeds`.
    pub fn new(make: PlanFactory, speeds: ReturnSpeeds) -> Self {
        TaskSequencer {
            make,
            speeds,
            current: None,
            finished_at: None,
            refused: [false; 3],
            home: None,
            returning: None,
            return_next: None,
            last_seen: None,
        }
    }
}

impl TaskSequencer {
    fn step_current(
        &mut self,
        input: &PlannerInput,
        actions: &mut Vec<PlannerAction>,
    ) -> TaskStatus {
        let Some(plan) = self.current.as_mut() else {
            return TaskStatus::Waiting;
        };
        let status = plan.step(input, actions);
        if let Some(o) = input.object {
            self.last_seen = Some(o.position);
        }
        if matches!(status, TaskStatus::Done | TaskStatus::Aborted(_)) {
            self.current = None;
            self.finished_at = Some(input.now_s);
        }
        if let (TaskStatus::Aborted(_), Some((p1, q1))) = (&status, self.home) {
            let (p0, q0) = input.loop_stats.pose();
            if (p1 - p0).norm() > RETURN_BEYOND_M {
                let r = self.speeds;
                let segment = |a, qa, b, qb| Segment::new(a, qa, b, qb, r.v_max, r.w_max, r.min_s);
                let up = Vector3::new(p0.x, p0.y, (p0.z + RETURN_RISE_M).min(p1.z));
                if up.z > p0.z + 1e-3 {
                    self.returning = Some((segment(p0, q0, up, q0), input.now_s));
                    self.return_next = Some(segment(up, q0, p1, q1));
                } else {
                    self.returning = Some((segment(p0, q0, p1, q1), input.now_s));
                    self.return_next = None;
                }
            }
        }
        status
    }
}

impl TaskPlanner for TaskSequencer {
    fn meeting_point(&self) -> Option<Vector3<f64>> {
        self.current.as_ref()?.meeting_point()
    }

    fn current_motion(&self) -> Option<super::task::CurrentMotion<'_>> {
        self.current.as_ref()?.current_motion()
    }

    fn step(&mut self, input: &PlannerInput, actions: &mut Vec<PlannerAction>) -> TaskStatus {
        if self.home.is_none() && input.loop_stats.ticks > 0 {
            self.home = Some(input.loop_stats.pose());
        }
        if self.current.is_some() {
            return self.step_current(input, actions);
        }
        if let Some((seg, t0)) = self.returning {
            let t = input.now_s - t0;
            actions.push(PlannerAction::Control(ControlCommand::Follow(
                seg.point(t, input.now_s),
            )));
            if t < seg.duration() {
                return TaskStatus::Running("return to the start pose");
            }
            if let Some(next) = self.return_next.take() {
                self.returning = Some((next, input.now_s));
                return TaskStatus::Running("return to the start pose");
            }
            if t < seg.duration() + 0.2 {
                return TaskStatus::Running("return to the start pose");
            }
            self.returning = None;
            self.finished_at = Some(input.now_s);
        }
        if let Some(t) = self.finished_at {
            if input.gripper.opening < 1.0 && !input.gripper.moving {
                actions.push(PlannerAction::OpenGripper);
            }
            let same_object = input.object.is_some_and(|o| {
                self.last_seen
                    .is_none_or(|p| (o.position - p).norm() <= NEW_OBJECT_M)
            });
            if same_object && input.now_s - t < REARM_S {
                return TaskStatus::Waiting;
            }
            self.finished_at = None;
        }
        let Some(object) = input.object else {
            return TaskStatus::Waiting;
        };
        if self.refused[object.class.index()] {
            return TaskStatus::Waiting;
        }
        match (self.make)(object.class) {
            Ok(plan) => {
                self.current = Some(plan);
                self.step_current(input, actions)
            }
            Err(why) => {
                self.refused[object.class.index()] = true;
                tracing::warn!(
                    "no plan for the {}: {why}; objects of this class are ignored",
                    object.class.name()
                );
                TaskStatus::Waiting
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::control::LoopStats;
    use crate::gripper::GripperState;
    use crate::plan::task::ObjectTrack;
    use std::sync::{Arc, Mutex};

    const SPEEDS: ReturnSpeeds = ReturnSpeeds {
        v_max: 0.3,
        w_max: 1.0,
        min_s: 0.5,
    };

    /// A plan that is done after `left` more steps.
    struct Counted {
        left: u32,
    }

    impl TaskPlanner for Counted {
        fn step(&mut self, _i: &PlannerInput, _a: &mut Vec<PlannerAction>) -> TaskStatus {
            if self.left == 0 {
                return TaskStatus::Done;
            }
            self.left -= 1;
            TaskStatus::Running("counting")
        }
    }

    /// A planner input at `now` with `object` seen and the hand `opening` wide.
    pub(crate) fn input(now: f64, object: Option<ObjectClass>, opening: f64) -> PlannerInput {
        PlannerInput {
            now_s: now,
            loop_stats: LoopStats::default(),
            gripper: GripperState {
                opening,
                moving: false,
                holding: false,
            },
            object: object.map(|class| ObjectTrack {
                class,
                t: now,
                position: Vector3::new(0.6, 0.2, 0.04),
                velocity: Vector3::zeros(),
                acceleration: Vector3::zeros(),
            }),
        }
    }

    #[test]
    fn runs_one_plan_per_object_and_rearms() {
        let made = Arc::new(Mutex::new(Vec::new()));
        let m = Arc::clone(&made);
        let mut seq = TaskSequencer::new(
            Box::new(move |class| {
                m.lock().expect("made").push(class);
                if class == ObjectClass::Bowl {
                    return Err("no bowl plan".into());
                }
                Ok(Box::new(Counted { left: 2 }) as Box<dyn TaskPlanner>)
            }),
            SPEEDS,
        );
        let mut actions = Vec::new();
        assert_eq!(
            seq.step(&input(0.0, None, 1.0), &mut actions),
            TaskStatus::Waiting
        );
        let orange = Some(ObjectClass::Orange);
        assert_eq!(
            seq.step(&input(0.1, orange, 1.0), &mut actions),
            TaskStatus::Running("counting")
        );
        seq.step(&input(0.2, orange, 1.0), &mut actions);
        assert_eq!(
            seq.step(&input(0.3, orange, 0.0), &mut actions),
            TaskStatus::Done
        );
        // Done: the hand is opened, the same object is not taken again at once.
        actions.clear();
        assert_eq!(
            seq.step(&input(0.4, orange, 0.0), &mut actions),
            TaskStatus::Waiting
        );
        assert_eq!(actions, vec![PlannerAction::OpenGripper]);
        assert_eq!(made.lock().expect("made").len(), 1);
        // Once nothing is in view, the next object starts a new plan.
        seq.step(&input(0.5, None, 1.0), &mut actions);
        let bottle = Some(ObjectClass::Bottle);
        assert_eq!(
            seq.step(&input(0.6, bottle, 1.0), &mut actions),
            TaskStatus::Running("counting")
        );
        for k in 0..3 {
            seq.step(&input(0.7 + f64::from(k) * 0.1, bottle, 1.0), &mut actions);
        }
        // The same object again after REARM_S: a retry.
        assert_eq!(
            seq.step(&input(1.2, bottle, 1.0), &mut actions),
            TaskStatus::Waiting
        );
        assert_eq!(
            seq.step(&input(1.0 + REARM_S + 0.1, bottle, 1.0), &mut actions),
            TaskStatus::Running("counting")
        );
        // Another object far from the last one starts at once.
        let mut far = input(5.0, bottle, 1.0);
        far.object = far.object.map(|mut o| {
            o.position.y += 0.3;
            o
        });
        for k in 0..4 {
            seq.step(&input(4.2 + f64::from(k) * 0.1, bottle, 1.0), &mut actions);
        }
        assert_eq!(
            seq.step(&far, &mut actions),
            TaskStatus::Running("counting")
        );
        // A class without a plan is refused once and then ignored.
        let mut seq2 = TaskSequencer::new(Box::new(|_| Err("none".into())), SPEEDS);
        let bowl = Some(ObjectClass::Bowl);
        assert_eq!(
            seq2.step(&input(0.0, bowl, 1.0), &mut actions),
            TaskStatus::Waiting
        );
        assert_eq!(
            seq2.step(&input(0.1, bowl, 1.0), &mut actions),
            TaskStatus::Waiting
        );
        assert_eq!(
            made.lock().expect("made").as_slice(),
            &[
                ObjectClass::Orange,
                ObjectClass::Bottle,
                ObjectClass::Bottle,
                ObjectClass::Bottle
            ]
        );
    }

    /// A plan that aborts at once.
    struct Aborting;

    impl TaskPlanner for Aborting {
        fn step(&mut self, _i: &PlannerInput, _a: &mut Vec<PlannerAction>) -> TaskStatus {
            TaskStatus::Aborted("test".into())
        }
    }

    #[test]
    fn after_an_abort_the_arm_returns_to_the_start_pose() {
        let mut seq = TaskSequencer::new(
            Box::new(|_| Ok(Box::new(Aborting) as Box<dyn TaskPlanner>)),
            SPEEDS,
        );
        let mut actions = Vec::new();
        let at = |now: f64, p: [f64; 3], object: bool| {
            let mut i = input(now, object.then_some(ObjectClass::Orange), 1.0);
            i.loop_stats.ticks = 1;
            i.loop_stats.position = p;
            i.loop_stats.orientation = [1.0, 0.0, 0.0, 0.0];
            i
        };
        let start = [0.3, 0.0, 0.5];
        seq.step(&at(0.0, start, false), &mut actions);
        let aborted = seq.step(&at(0.1, [0.5, 0.2, 0.1], true), &mut actions);
        assert!(matches!(aborted, TaskStatus::Aborted(_)));
        actions.clear();
        let status = seq.step(&at(0.2, [0.5, 0.2, 0.1], true), &mut actions);
        assert_eq!(status, TaskStatus::Running("return to the start pose"));
        let Some(PlannerAction::Control(ControlCommand::Follow(p))) = actions.first() else {
            panic!("a streamed return: {actions:?}");
        };
        assert!((p.target.position - Vector3::new(0.5, 0.2, 0.1)).norm() < 0.01);
        // The return first rises RETURN_RISE_M straight up, then moves across; it ends at
        // the start pose.
        let mut last = p.target.position;
        let mut now = 0.2;
        while now < 10.0 {
            now += 0.01;
            actions.clear();
            seq.step(&at(now, [0.5, 0.2, 0.1], true), &mut actions);
            let Some(PlannerAction::Control(ControlCommand::Follow(p))) = actions.first() else {
                break;
            };
            let x = p.target.position;
            if x.z < 0.1 + RETURN_RISE_M - 1e-9 {
                assert!(
                    (x.xy() - Vector3::new(0.5, 0.2, 0.0).xy()).norm() < 1e-9,
                    "moved across before rising: {x}"
                );
            }
            last = x;
        }
        assert!((last - Vector3::from(start)).norm() < 1e-9, "{last}");
    }
}
