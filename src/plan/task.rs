//! The contract between the task planner and the rest of the daemon.
//!
//! A planner is a state machine stepped by its caller: the batch simulation steps it
//! every 1 ms tick on the virtual clock (deterministic), `graspd run`'s planner thread
//! steps it at its own rate against the real loop. Each step it gets the newest
//! [`PlannerInput`] (robot time, the loop's published state, the hand's state, the
//! newest object track) and pushes [`PlannerAction`]s (commands for the 1 kHz loop's
//! handoff, hand commands) into a caller-owned buffer.

use nalgebra::{UnitQuaternion, Vector3};

use crate::control::{CartesianTarget, ControlCommand, LoopStats};
use crate::gripper::GripperState;
use crate::object::ObjectClass;

/// The newest estimate of the object to pick, from the estimation stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectTrack {
    /// What it is.
    pub class: ObjectClass,
    /// Time the estimate is for (s, robot clock; a camera capture time).
    pub t: f64,
    /// Position (m, base frame).
    pub position: Vector3<f64>,
    /// Velocity (m/s, base frame); zero for a static object.
    pub velocity: Vector3<f64>,
    /// Acceleration (m/s², base frame) of the tracker's model.
    pub acceleration: Vector3<f64>,
}

impl ObjectTrack {
    /// The constant-acceleration prediction at time `t_future` (the tracker's model,
    /// `x + v τ + a τ²/2` with `τ = t_future − t`).
    pub fn predict(&self, t_future: f64) -> Vector3<f64> {
        let tau = t_future - self.t;
        self.position + self.velocity * tau + self.acceleration * (0.5 * tau * tau)
    }

    /// Age of the estimate at `now` (s).
    pub fn age(&self, now: f64) -> f64 {
        now - self.t
    }
}

/// What a planner sees at one step.
#[derive(Debug, Clone, Copy)]
pub struct PlannerInput {
    /// Robot time (s).
    pub now_s: f64,
    /// The loop's newest published state (pose, mode, errors).
    pub loop_stats: LoopStats,
    /// The hand's state.
    pub gripper: GripperState,
    /// The newest object track, if any object is seen.
    pub object: Option<ObjectTrack>,
}

/// What a planner asks for.
// `Control` is much larger than the other variants; boxing it would allocate per action,
// while the actions live in a reused, caller-owned buffer.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlannerAction {
    /// Send this to the 1 kHz loop.
    Control(ControlCommand),
    /// Start opening the hand.
    OpenGripper,
    /// Start closing the hand.
    CloseGripper,
}

/// Where a task stands.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskStatus {
    /// Waiting for an object to be seen.
    Waiting,
    /// Executing a named step.
    Running(&'static str),
    /// The object was placed.
    Done,
    /// The task gave up and retreated; why.
    Aborted(String),
}

/// A pick-and-place planner.
pub trait TaskPlanner: Send {
    /// One step: reads `input`, pushes actions into `actions` (cleared by the caller).
    fn step(&mut self, input: &PlannerInput, actions: &mut Vec<PlannerAction>) -> TaskStatus;

    /// Where the planner means to meet a moving object (m, base frame), while it goes
    /// there; `None` for planners that do not meet objects (for recordings and views).
    fn meeting_point(&self) -> Option<Vector3<f64>> {
        None
    }

    /// Until when (s, task time) the planner follows the object through an occlusion it
    /// planned (the hand over the object hides it from the cameras): a stale or lost
    /// estimate is then expected, and the planner's commands toward the predicted object
    /// are not moves toward a stale target. `None` (the default) = no such occlusion now.
    fn planned_occlusion_until(&self) -> Option<f64> {
        None
    }

    /// The motion the planner streams now, for recordings and views (the planned path
    /// ahead of the arm); `None` (the default) while it streams none.
    fn current_motion(&self) -> Option<CurrentMotion<'_>> {
        None
    }
}

/// A motion a planner started ([`TaskPlanner::current_motion`]).
#[derive(Debug, Clone, Copy)]
pub struct CurrentMotion<'a> {
    /// Counts the motions the planner started: with `start_s`, which motion this is.
    pub serial: u64,
    /// Planner time it started at (s, [`PlannerInput::now_s`]'s clock).
    pub start_s: f64,
    /// The motion (its point at motion time `t` is the set-point streamed at `start_s + t`).
    pub motion: &'a super::moves::Move,
}

/// The command a planner sends when it gives up: rise `rise_m` straight up from where
/// the arm is (not from where the plan wanted it), keeping the orientation, no higher
/// than `z_max` (the safety layer's box). The loop's target filter spreads the step over
/// its smoothing time; the arm then holds there. Shared by both task planners.
pub fn retreat_upward(
    arm: (Vector3<f64>, UnitQuaternion<f64>),
    rise_m: f64,
    z_max: f64,
) -> PlannerAction {
    let (p, q) = arm;
    let z = (p.z + rise_m.max(0.0)).min(z_max).max(p.z);
    PlannerAction::Control(ControlCommand::Track(CartesianTarget {
        position: Vector3::new(p.x, p.y, z),
        orientation: q,
        gains: None,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target_of(a: PlannerAction) -> CartesianTarget {
        match a {
            PlannerAction::Control(ControlCommand::Track(t)) => t,
            other => panic!("not a Track: {other:?}"),
        }
    }

    #[test]
    fn retreat_rises_from_the_arm_and_stays_inside_the_box() {
        let q = UnitQuaternion::from_euler_angles(3.1, 0.0, 0.2);
        let t = target_of(retreat_upward((Vector3::new(0.5, 0.1, 0.05), q), 0.1, 0.7));
        assert!((t.position - Vector3::new(0.5, 0.1, 0.15)).norm() < 1e-12);
        assert_eq!(t.orientation, q);
        // Near the top of the box: capped at z_max, never lowered.
        let t = target_of(retreat_upward((Vector3::new(0.5, 0.1, 0.65), q), 0.1, 0.7));
        assert!((t.position.z - 0.7).abs() < 1e-12);
        let t = target_of(retreat_upward((Vector3::new(0.5, 0.1, 0.8), q), 0.1, 0.7));
        assert!((t.position.z - 0.8).abs() < 1e-12);
    }
}
