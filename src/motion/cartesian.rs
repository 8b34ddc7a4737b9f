//! Cartesian DMP: a position DMP ([`PositionDmp`]) and an orientation DMP
//! ([`QuaternionDmp`]) learned from the same demonstration and run on one clock.
//!
//! # Goals (paper A §3.6)
//!
//! With the demonstration `x̂(t)` (position `p̂`, orientation `q̂`) and a start pose
//! `(p, q)` (usually the arm's current pose):
//!
//! - [`Goal::Demo`]: the demonstration's last pose.
//! - [`Goal::Explicit`]: a given pose (standard DMP generalisation).
//! - [`Goal::Difference`], eq. 24: `x̄_start = x`, `x̄_end = x + δ`,
//!   `δ = x̂_end − x̂_start`. For the position `g = p + (p̂_end − p̂_start)` (m, base
//!   frame); for the orientation the demonstrated relative rotation, taken in the
//!   base frame, is applied to the current orientation: `g = (q̂_end ∗ q̂_start‾) ∗ q`.
//!   Then `g − y0` equals the demonstration's in every coordinate, so the rollout is
//!   the demonstration translated by `p − p̂_start` and rotated by
//!   `C = q̂_start‾ ∗ q` on the right (see [`super::quaternion_dmp`]), whatever the
//!   size of the difference between the current and the demonstrated start.
//!
//! τ is the rollout's duration (default: the demonstration's).

use nalgebra::{UnitQuaternion, Vector3};

use super::demo::Demonstration;
use super::dmp::{LearnError, MotionConfig, PositionDmp, PositionRun, PositionState, substeps};
use super::quaternion_dmp::{OrientationRun, OrientationState, QuaternionDmp};
use super::rollout::{CartesianTrajectory, MAX_DURATION_S, MAX_SAMPLES, RolloutError};

/// An end-effector pose: position (m) and orientation, base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position (m).
    pub position: Vector3<f64>,
    /// Orientation.
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// A pose from its parts.
    pub fn new(position: Vector3<f64>, orientation: UnitQuaternion<f64>) -> Pose {
        Pose {
            position,
            orientation,
        }
    }

    /// Every component finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().all(|v| v.is_finite())
            && self.orientation.coords.iter().all(|v| v.is_finite())
    }
}

/// Where a rollout goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Goal {
    /// The demonstration's last pose.
    Demo,
    /// This pose.
    Explicit(Pose),
    /// Start + the demonstrated displacement (paper A eq. 24).
    Difference,
}

/// What to generate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutSpec {
    /// Start pose (the arm's current pose, or the demonstration's start).
    pub start: Pose,
    /// Goal.
    pub goal: Goal,
    /// Duration τ (s); `None` = the demonstration's.
    pub duration_s: Option<f64>,
    /// Output sample interval (s), e.g. 0.001 for the 1 kHz loop.
    pub dt_s: f64,
}

/// Position and orientation DMPs learned from one demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct CartesianDmp {
    position: PositionDmp,
    orientation: QuaternionDmp,
    demo_start: Pose,
    demo_end: Pose,
}

impl CartesianDmp {
    /// Learns both DMPs from a demonstration.
    pub fn learn(demo: &Demonstration, config: &MotionConfig) -> Result<CartesianDmp, LearnError> {
        let samples = demo.samples();
        let times: Vec<f64> = samples.iter().map(|s| s.t).collect();
        let positions: Vec<Vector3<f64>> = samples.iter().map(|s| s.pose.position).collect();
        let orientations: Vec<UnitQuaternion<f64>> =
            samples.iter().map(|s| s.pose.orientation).collect();
        Ok(CartesianDmp {
            position: PositionDmp::learn(&times, &positions, config)?,
            orientation: QuaternionDmp::learn(&times, &orientations, config)?,
            demo_start: demo.start(),
            demo_end: demo.end(),
        })
    }

    /// The position DMP.
    pub fn position(&self) -> &PositionDmp {
        &self.position
    }

    /// The orientation DMP.
    pub fn orientation(&self) -> &QuaternionDmp {
        &self.orientation
    }

    /// The demonstration's first pose.
    pub fn demo_start(&self) -> Pose {
        self.demo_start
    }

    /// The demonstration's last pose.
    pub fn demo_end(&self) -> Pose {
        self.demo_end
    }

    /// The demonstration's duration (s).
    pub fn demo_duration(&self) -> f64 {
        self.position.demo_duration()
    }

    /// The goal pose a rollout from `start` has (paper A eq. 24 for [`Goal::Difference`]).
    pub fn goal_pose(&self, start: &Pose, goal: &Goal) -> Pose {
        match goal {
            Goal::Demo => self.demo_end,
            Goal::Explicit(p) => *p,
            Goal::Difference => {
                let delta_p = self.demo_end.position - self.demo_start.position;
                let delta_q = self.demo_end.orientation * self.demo_start.orientation.inverse();
                Pose::new(start.position + delta_p, delta_q * start.orientation)
            }
        }
    }

    /// A stepper from `start` to `goal` taking `duration_s` (s): advance it with
    /// [`CartesianStepper::step`] (no allocation).
    pub fn stepper(
        &self,
        start: Pose,
        goal: Pose,
        duration_s: f64,
    ) -> Result<CartesianStepper<'_>, RolloutError> {
        if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= MAX_DURATION_S) {
            return Err(RolloutError::Duration { value: duration_s });
        }
        if !start.is_finite() {
            return Err(RolloutError::NonFinitePose { which: "start" });
        }
        if !goal.is_finite() {
            return Err(RolloutError::NonFinitePose { which: "goal" });
        }
        let pos_run = PositionRun {
            start: start.position,
            goal: goal.position,
            tau: duration_s,
        };
        let ori_run = OrientationRun {
            start: start.orientation,
            goal: goal.orientation,
            tau: duration_s,
        };
        Ok(CartesianStepper {
            dmp: self,
            pos: self.position.initial_state(&pos_run),
            ori: self.orientation.initial_state(&ori_run),
            ori_amplitude: QuaternionDmp::amplitude(&ori_run),
            h_max: self
                .position
                .max_substep(duration_s)
                .min(self.orientation.max_substep(duration_s)),
            pos_run,
            ori_run,
            t: 0.0,
        })
    }

    /// Precomputes a rollout into a buffer (see [`super::rollout`] for why).
    pub fn rollout(&self, spec: &RolloutSpec) -> Result<CartesianTrajectory, RolloutError> {
        let duration = spec.duration_s.unwrap_or(self.demo_duration());
        let dt = spec.dt_s;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(RolloutError::Dt { value: dt });
        }
        let goal = self.goal_pose(&spec.start, &spec.goal);
        let mut stepper = self.stepper(spec.start, goal, duration)?;
        let intervals = (duration / dt - 1e-9).ceil().max(1.0);
        if intervals + 1.0 > MAX_SAMPLES as f64 {
            return Err(RolloutError::TooManySamples {
                duration_s: duration,
                dt_s: dt,
                max: MAX_SAMPLES,
            });
        }
        let count = intervals as usize + 1;
        let mut poses = Vec::with_capacity(count);
        poses.push(stepper.pose());
        for k in 1..count {
            let t = if k + 1 == count {
                duration
            } else {
                k as f64 * dt
            };
            poses.push(stepper.step(t - stepper.time()));
        }
        Ok(CartesianTrajectory::new(dt, duration, poses, goal))
    }
}

/// A running Cartesian DMP, advanced in place: no allocation per step, so it may be
/// stepped inside the control loop (the daemon precomputes instead, see
/// [`super::rollout`]).
#[derive(Debug, Clone)]
pub struct CartesianStepper<'a> {
    dmp: &'a CartesianDmp,
    pos_run: PositionRun,
    ori_run: OrientationRun,
    ori_amplitude: Vector3<f64>,
    pos: PositionState,
    ori: OrientationState,
    h_max: f64,
    t: f64,
}

impl CartesianStepper<'_> {
    /// Advances by `dt` (s) in RK4 sub-steps; returns the new pose. A `dt` that is
    /// not a positive finite number leaves the state unchanged.
    pub fn step(&mut self, dt: f64) -> Pose {
        let (n, h) = substeps(dt, self.h_max);
        for _ in 0..n {
            self.dmp
                .position
                .rk4_step(&self.pos_run, &mut self.pos, self.t, h);
            self.dmp.orientation.rk4_step(
                &self.ori_run,
                &self.ori_amplitude,
                &mut self.ori,
                self.t,
                h,
            );
            self.t += h;
        }
        self.pose()
    }

    /// The current pose.
    pub fn pose(&self) -> Pose {
        Pose::new(self.pos.y, self.ori.q)
    }

    /// Linear velocity (m/s) and angular velocity (rad/s, base frame).
    pub fn velocity(&self) -> (Vector3<f64>, Vector3<f64>) {
        (
            self.pos.v / self.pos_run.tau,
            self.ori.eta / self.ori_run.tau,
        )
    }

    /// Time since the start (s).
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The goal pose.
    pub fn goal(&self) -> Pose {
        Pose::new(self.pos_run.goal, self.ori_run.goal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::CartesianTrajectory;
    use crate::motion::synthetic::{DemoShape, min_jerk_demo};

    fn learned() -> (Demonstration, CartesianDmp) {
        let demo = min_jerk_demo(&DemoShape::default());
        let dmp = CartesianDmp::learn(&demo, &MotionConfig::default()).unwrap();
        (demo, dmp)
    }

    #[test]
    fn difference_mode_replays_the_displacement_from_anywhere() {
        let (demo, dmp) = learned();
        let start = Pose::new(
            Vector3::new(0.3, -0.25, 0.5),
            UnitQuaternion::from_euler_angles(2.5, 0.4, -0.7),
        );
        let traj = dmp
            .rollout(&RolloutSpec {
                start,
                goal: Goal::Difference,
                duration_s: None,
                dt_s: 1e-3,
            })
            .unwrap();
        let offset = start.position - demo.start().position;
        let c = demo.start().orientation.inverse() * start.orientation;
        assert_eq!(traj.len(), demo.samples().len());
        let (mut worst_p, mut worst_q) = (0.0f64, 0.0f64);
        for (s, (_, pose)) in demo.samples().iter().zip(traj.iter()) {
            worst_p = worst_p.max((pose.position - (s.pose.position + offset)).norm());
            worst_q = worst_q.max(pose.orientation.angle_to(&(s.pose.orientation * c)));
        }
        assert!(worst_p < 1e-3, "{worst_p} m");
        assert!(worst_q < 5e-3, "{worst_q} rad");
        let g = traj.goal();
        assert!((g.position - (demo.end().position + offset)).norm() < 1e-12);
        assert!(g.orientation.angle_to(&(demo.end().orientation * c)) < 1e-12);
    }

    #[test]
    fn explicit_goal_is_reached() {
        let (demo, dmp) = learned();
        let goal = Pose::new(
            Vector3::new(0.5, 0.2, 0.25),
            UnitQuaternion::from_euler_angles(3.0, -0.2, 0.5),
        );
        let traj = dmp
            .rollout(&RolloutSpec {
                start: demo.start(),
                goal: Goal::Explicit(goal),
                duration_s: Some(1.5),
                dt_s: 1e-3,
            })
            .unwrap();
        let (p, q) = traj.sample(traj.duration());
        assert!((p - goal.position).norm() < 5e-4);
        assert!(q.angle_to(&goal.orientation) < 5e-3);
    }

    #[test]
    fn stepper_matches_the_precomputed_rollout() {
        let (demo, dmp) = learned();
        let spec = RolloutSpec {
            start: demo.start(),
            goal: Goal::Demo,
            duration_s: None,
            dt_s: 1e-3,
        };
        let traj = dmp.rollout(&spec).unwrap();
        let mut s = dmp.stepper(demo.start(), demo.end(), 2.0).unwrap();
        for k in 1..=500 {
            let p = s.step(1e-3);
            let (tp, tq) = traj.sample(k as f64 * 1e-3);
            assert!((p.position - tp).norm() < 1e-12);
            assert!(p.orientation.angle_to(&tq) < 1e-9);
        }
        assert!(s.velocity().0.norm() > 0.0);
    }

    #[test]
    fn noisy_demonstrations_are_still_reproduced() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        // 0.1 mm and 1 mrad white measurement noise on every sample, clock offset 100 s.
        let mut rng = rand::rngs::SmallRng::seed_from_u64(7);
        let pn = Normal::new(0.0, 1e-4).unwrap();
        let qn = Normal::new(0.0, 1e-3).unwrap();
        let clean = crate::motion::synthetic::min_jerk_samples(&DemoShape::default());
        let noisy: Vec<_> = clean
            .iter()
            .map(|s| {
                let dp = Vector3::from_fn(|_, _| pn.sample(&mut rng));
                let dq = Vector3::from_fn(|_, _| qn.sample(&mut rng));
                crate::motion::DemoSample {
                    t: s.t + 100.0,
                    pose: Pose::new(
                        s.pose.position + dp,
                        UnitQuaternion::from_scaled_axis(dq) * s.pose.orientation,
                    ),
                }
            })
            .collect();
        let demo = Demonstration::from_samples(noisy, vec![], "<noisy>").unwrap();
        let dmp = CartesianDmp::learn(&demo, &MotionConfig::default()).unwrap();
        let traj = dmp
            .rollout(&RolloutSpec {
                start: clean[0].pose,
                goal: Goal::Explicit(clean[clean.len() - 1].pose),
                duration_s: None,
                dt_s: 1e-3,
            })
            .unwrap();
        let n = clean.len() as f64;
        let (mut sp, mut sq) = (0.0, 0.0);
        for (s, (_, p)) in clean.iter().zip(traj.iter()) {
            sp += (p.position - s.pose.position).norm_squared();
            sq += p.orientation.angle_to(&s.pose.orientation).powi(2);
        }
        assert!(
            (sp / n).sqrt() < 1e-3,
            "position rmse {} m",
            (sp / n).sqrt()
        );
        assert!(
            (sq / n).sqrt() < 1e-2,
            "orientation rmse {} rad",
            (sq / n).sqrt()
        );
    }

    #[test]
    fn trajectories_can_cross_threads() {
        fn send_sync<T: Send + Sync + 'static>() {}
        send_sync::<CartesianTrajectory>();
        send_sync::<CartesianDmp>();
    }

    fn shared() -> &'static (Demonstration, CartesianDmp) {
        static LEARNED: std::sync::OnceLock<(Demonstration, CartesianDmp)> =
            std::sync::OnceLock::new();
        LEARNED.get_or_init(learned)
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config::with_cases(24))]

        /// Any goal near the workspace: the rollout ends at it, every quaternion is unit.
        #[test]
        fn random_goals_are_reached_on_the_unit_sphere(
            dp in proptest::array::uniform3(-0.2f64..0.2),
            dr in proptest::array::uniform3(-0.9f64..0.9),
            ds in proptest::array::uniform3(-0.2f64..0.2),
            dq in proptest::array::uniform3(-0.9f64..0.9),
            duration in 0.5f64..3.0,
            difference in proptest::bool::ANY,
        ) {
            let (demo, dmp) = shared();
            let start = Pose::new(
                demo.start().position + Vector3::from(ds),
                UnitQuaternion::from_scaled_axis(Vector3::from(dq)) * demo.start().orientation,
            );
            let goal = if difference {
                Goal::Difference
            } else {
                Goal::Explicit(Pose::new(
                    demo.end().position + Vector3::from(dp),
                    UnitQuaternion::from_scaled_axis(Vector3::from(dr)) * demo.end().orientation,
                ))
            };
            let traj = dmp
                .rollout(&RolloutSpec { start, goal, duration_s: Some(duration), dt_s: 1e-3 })
                .unwrap();
            for p in traj.poses() {
                proptest::prop_assert!(p.is_finite());
                proptest::prop_assert!((p.orientation.quaternion().norm() - 1.0).abs() < 1e-9);
            }
            let g = traj.goal();
            let end = traj.final_pose();
            let ep = (end.position - g.position).norm();
            let eq = end.orientation.angle_to(&g.orientation);
            proptest::prop_assert!(ep < 5e-4, "position error {} m", ep);
            proptest::prop_assert!(eq < 5e-3, "orientation error {} rad", eq);
        }
    }

    #[test]
    fn bad_specs_are_refused() {
        let (demo, dmp) = learned();
        let mut spec = RolloutSpec {
            start: demo.start(),
            goal: Goal::Demo,
            duration_s: Some(0.0),
            dt_s: 1e-3,
        };
        assert!(matches!(
            dmp.rollout(&spec),
            Err(RolloutError::Duration { .. })
        ));
        spec.duration_s = Some(f64::NAN);
        assert!(matches!(
            dmp.rollout(&spec),
            Err(RolloutError::Duration { .. })
        ));
        spec.duration_s = None;
        spec.dt_s = -1.0;
        assert!(matches!(dmp.rollout(&spec), Err(RolloutError::Dt { .. })));
        spec.dt_s = 1e-9;
        assert!(matches!(
            dmp.rollout(&spec),
            Err(RolloutError::TooManySamples { .. })
        ));
        spec.dt_s = 1e-3;
        spec.start.position.x = f64::NAN;
        assert!(matches!(
            dmp.rollout(&spec),
            Err(RolloutError::NonFinitePose { which: "start" })
        ));
    }
}
