//! What the planners move the arm with: minimum-jerk segments and DMP rollouts,
//! streamed to the loop as [`TrajectoryPoint`]s; and the demonstrations they use.

use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};

use super::segment::Segment;
use super::stream::trajectory_point;
use crate::control::TrajectoryPoint;
use crate::motion::demo::Demonstration;
use crate::motion::{CartesianDmp, CartesianTrajectory, Goal, MotionConfig, Pose, RolloutSpec};
use crate::object::ObjectClass;

/// The shipped demonstrations (models/demos/), embedded.
pub const ORANGE_PICK_DEMO: &str = include_str!("../../models/demos/orange_pick.csv");
/// See [`ORANGE_PICK_DEMO`].
pub const ORANGE_PLACE_DEMO: &str = include_str!("../../models/demos/orange_place.csv");
/// See [`ORANGE_PICK_DEMO`].
pub const BOTTLE_PICK_DEMO: &str = include_str!("../../models/demos/bottle_pick.csv");
/// See [`ORANGE_PICK_DEMO`].
pub const BOTTLE_PLACE_DEMO: &str = include_str!("../../models/demos/bottle_place.csv");

/// Why a plan could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// A demonstration could not be loaded.
    #[error("{0}")]
    Demo(#[from] crate::motion::DemoError),
    /// A DMP could not be learned or rolled out.
    #[error("DMP of {demo}: {message}")]
    Dmp {
        /// The demonstration.
        demo: String,
        /// What failed.
        message: String,
    },
    /// The class has no plan of this kind.
    #[error("no {kind} plan for the {class}")]
    NoPlan {
        /// `static` or `conveyor`.
        kind: &'static str,
        /// The class.
        class: &'static str,
    },
}

/// A learned DMP with the name of its demonstration.
#[derive(Debug, Clone)]
pub struct NamedDmp {
    /// File name or `embedded …`.
    pub name: String,
    /// The DMP.
    pub dmp: CartesianDmp,
}

impl NamedDmp {
    /// Learns from a file, or the embedded text when `path` is `None`.
    pub fn load(
        path: Option<&Path>,
        embedded: &str,
        embedded_name: &str,
        motion: &MotionConfig,
    ) -> Result<Self, PlanError> {
        let (demo, name) = match path {
            Some(p) => (Demonstration::load(p)?, p.display().to_string()),
            None => (
                Demonstration::parse(embedded, embedded_name)?,
                embedded_name.to_string(),
            ),
        };
        let dmp = CartesianDmp::learn(&demo, motion).map_err(|e| PlanError::Dmp {
            demo: name.clone(),
            message: e.to_string(),
        })?;
        Ok(NamedDmp { name, dmp })
    }

    /// The pick and place demos of `class` (orange, bottle) from `[tasks]` or the shipped ones.
    pub fn for_class(
        class: ObjectClass,
        tasks: &super::TasksConfig,
        motion: &MotionConfig,
    ) -> Result<(NamedDmp, NamedDmp), PlanError> {
        let (c, pick, place, pick_name, place_name) = match class {
            ObjectClass::Orange => (
                &tasks.orange,
                ORANGE_PICK_DEMO,
                ORANGE_PLACE_DEMO,
                "embedded models/demos/orange_pick.csv",
                "embedded models/demos/orange_place.csv",
            ),
            ObjectClass::Bottle => (
                &tasks.bottle,
                BOTTLE_PICK_DEMO,
                BOTTLE_PLACE_DEMO,
                "embedded models/demos/bottle_pick.csv",
                "embedded models/demos/bottle_place.csv",
            ),
            ObjectClass::Bowl => {
                return Err(PlanError::NoPlan {
                    kind: "static",
                    class: "bowl",
                });
            }
        };
        Ok((
            Self::load(c.pick_demo.as_deref(), pick, pick_name, motion)?,
            Self::load(c.place_demo.as_deref(), place, place_name, motion)?,
        ))
    }

    /// The difference-mode rollout (paper A eq. 24) from `start`.
    pub fn rollout_from(&self, start: Pose) -> Result<CartesianTrajectory, PlanError> {
        self.dmp
            .rollout(&RolloutSpec {
                start,
                goal: Goal::Difference,
                duration_s: None,
                dt_s: 0.001,
            })
            .map_err(|e| PlanError::Dmp {
                demo: self.name.clone(),
                message: e.to_string(),
            })
    }

    /// The demonstrated displacement (end − start, m).
    pub fn displacement(&self) -> Vector3<f64> {
        self.dmp.demo_end().position - self.dmp.demo_start().position
    }
}

/// One motion of a plan.
#[derive(Debug, Clone)]
pub enum Move {
    /// A minimum-jerk segment.
    Segment(Segment),
    /// A DMP rollout.
    Trajectory(Box<CartesianTrajectory>),
    /// Setting an object down ([`Move::set_down`]): a segment to `touchdown_m` above the
    /// place, at rest there, then the last `touchdown_m` slowly (at most `touchdown_speed`).
    SetDown {
        /// To above the place.
        above: Segment,
        /// The slow last part.
        touchdown: Segment,
        /// The object stands on the table once the measured TCP is this far (m) above the
        /// streamed set-point: the move ends there ([`Move::touched_down`]).
        contact_m: f64,
    },
}

impl Move {
    /// Lowers a held object from `from` onto the place pose `to` (`[tasks]` speeds): the
    /// object meets the table in the last `touchdown_m`, at most at `touchdown_speed`,
    /// instead of at the segment's speed. A held object touching the table at ≈0.3 m/s (a
    /// bowl hanging tilted from its rim touches up to 3 cm early) is an impact that spins
    /// the wrist past the guard's joint-velocity limit (measured: 26 of 35 conveyor safety
    /// stops in 160 trials at 2–14 cm/s were joint 6 during `lower to place`, at 2.4–2.7
    /// rad/s against 2.35). When `from` is less than `touchdown_m` above `to`, all of it is
    /// slow. The planners start the release once the object stands on the table
    /// ([`Move::touched_down`]) and let the move go on meanwhile.
    pub fn set_down(
        from: (Vector3<f64>, UnitQuaternion<f64>),
        to: (Vector3<f64>, UnitQuaternion<f64>),
        tasks: &super::TasksConfig,
    ) -> Move {
        let t = tasks;
        let seg = |a, b, v| t.segment(a, b, v);
        let above = (to.0 + Vector3::new(0.0, 0.0, t.touchdown_m), to.1);
        let slow = t.touchdown_speed.min(t.segment_speed);
        if t.touchdown_m <= 0.0 || from.0.z <= above.0.z {
            // At rest at once, then the slow part.
            return Move::SetDown {
                above: seg(from, from, slow),
                touchdown: seg(from, to, slow),
                contact_m: t.touchdown_contact_m,
            };
        }
        Move::SetDown {
            above: seg(from, above, t.segment_speed),
            touchdown: seg(above, to, slow),
            contact_m: t.touchdown_contact_m,
        }
    }

    /// For a [`Move::SetDown`]: whether the object stands on the table at move time `t`,
    /// the measured TCP height being `tcp_z` (m): the TCP is `contact_m` above the
    /// set-point (the table holds the object up while the set-point goes on down). Always
    /// false for other moves.
    pub fn touched_down(&self, t: f64, tcp_z: f64) -> bool {
        match self {
            Move::SetDown { contact_m, .. } => {
                tcp_z - self.point(t, 0.0).target.position.z > *contact_m
            }
            _ => false,
        }
    }

    /// Duration (s).
    pub fn duration(&self) -> f64 {
        match self {
            Move::Segment(s) => s.duration(),
            Move::Trajectory(t) => t.duration(),
            Move::SetDown {
                above, touchdown, ..
            } => above.duration() + touchdown.duration(),
        }
    }

    /// Final pose.
    pub fn end(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        match self {
            Move::Segment(s) => s.end(),
            Move::Trajectory(t) => {
                let p = t.final_pose();
                (p.position, p.orientation)
            }
            Move::SetDown { touchdown, .. } => touchdown.end(),
        }
    }

    /// The point at move time `t` for robot time `now`.
    pub fn point(&self, t: f64, now: f64) -> TrajectoryPoint {
        match self {
            Move::Segment(s) => s.point(t, now),
            Move::Trajectory(traj) => trajectory_point(traj, t, now, None),
            Move::SetDown { above, .. } if t < above.duration() => above.point(t, now),
            Move::SetDown {
                above, touchdown, ..
            } => touchdown.point(t - above.duration(), now),
        }
    }

    /// True when every point lies in the box.
    pub fn inside(&self, min: &[f64; 3], max: &[f64; 3]) -> bool {
        let segment_inside = |s: &Segment| {
            let (a, b) = (s.point(0.0, 0.0).target.position, s.end().0);
            (0..3).all(|i| a[i] >= min[i] && a[i] <= max[i] && b[i] >= min[i] && b[i] <= max[i])
        };
        match self {
            Move::Segment(s) => segment_inside(s),
            Move::Trajectory(t) => t.first_outside(min, max).is_none(),
            Move::SetDown {
                above, touchdown, ..
            } => segment_inside(above) && segment_inside(touchdown),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::TasksConfig;

    #[test]
    fn set_down_meets_the_table_slowly_and_ends_at_the_place() {
        let tasks = TasksConfig::default();
        let q = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let place = Vector3::new(0.30, -0.40, 0.0425);
        let from = place + Vector3::new(0.0, 0.0, tasks.hover_m);
        let m = Move::set_down((from, q), (place, q), &tasks);
        assert!(matches!(m, Move::SetDown { .. }), "{m:?}");
        assert!((m.end().0 - place).norm() < 1e-12);
        let (mut t, mut fastest_low, mut fastest) = (0.0, 0.0f64, 0.0f64);
        while t <= m.duration() {
            let p = m.point(t, t);
            let v = p.linear_velocity.norm();
            fastest = fastest.max(v);
            if p.target.position.z < place.z + tasks.touchdown_m - 1e-9 {
                fastest_low = fastest_low.max(v);
            }
            t += 0.001;
        }
        // The old single segment at `segment_speed` was still at ~0.2 m/s 2 cm above.
        assert!(
            fastest_low <= tasks.touchdown_speed + 1e-9,
            "{fastest_low} m/s within {} m of the place",
            tasks.touchdown_m
        );
        assert!(
            fastest > tasks.touchdown_speed,
            "the way down is not all slow"
        );
        assert!((m.point(m.duration() + 1.0, 0.0).target.position - place).norm() < 1e-12);
        // Contact: the TCP held up above the set-point by more than `touchdown_contact_m`.
        let t = m.duration() - 0.1;
        let z = m.point(t, t).target.position.z;
        assert!(!m.touched_down(t, z + tasks.touchdown_contact_m * 0.5));
        assert!(m.touched_down(t, z + tasks.touchdown_contact_m * 1.5));
        let plain = Move::Segment(Segment::new(from, q, place, q, 0.35, 1.2, 0.5));
        assert!(!plain.touched_down(t, z + 1.0));
        // Already low: all of it slow.
        let low = place + Vector3::new(0.0, 0.0, 0.01);
        let m = Move::set_down((low, q), (place, q), &tasks);
        assert!((m.end().0 - place).norm() < 1e-12);
        let mut t = 0.0;
        while t <= m.duration() {
            assert!(m.point(t, t).linear_velocity.norm() <= tasks.touchdown_speed + 1e-9);
            t += 0.01;
        }
    }
}
