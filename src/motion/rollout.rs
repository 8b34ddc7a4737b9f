//! Real-time use of a DMP: the rollout is **precomputed into a fixed buffer before
//! the motion starts**, and the 1 kHz loop only reads it.
//!
//! # Why precomputed, not stepped in the loop
//!
//! Both are possible: [`super::CartesianStepper`] advances the DMP in place
//! without allocating. The loop nevertheless gets a [`CartesianTrajectory`] because
//!
//! - the whole path can be checked before the arm moves: finite values, unit
//!   quaternions, the safety workspace ([`CartesianTrajectory::first_outside`]); a
//!   stepped DMP would discover a bad target only when the arm is already there;
//! - the loop's cost per tick is constant and tiny (an index, one lerp, one slerp:
//!   tens of nanoseconds), independent of the kernel count, the sub-step count and
//!   of `exp()` timing, which keeps the 1 ms deadline easy;
//! - the paper's use has a known start and goal when the motion is planned (the
//!   object was localised first, §4.2), so nothing is lost by computing ahead; a
//!   new goal is a new trajectory from the planner;
//! - the memory is small: 56 bytes a sample, 112 kB for a 2 s motion at 1 kHz,
//!   and learning plus precomputing takes milliseconds (see `benches/dmp.rs`).
//!
//! The planner builds the trajectory (allocation happens there) and hands it to
//! the loop once, e.g. as an `Arc<CartesianTrajectory>` through the existing
//! handoff. The loop must not free it: keep a clone on the planner side (or send
//! it back) so the last reference is never dropped in the real-time thread.
//!
//! # Sampling
//!
//! Samples lie at `t_k = k·dt` (the last one at the duration exactly). For time `t`
//! (s since the start), [`CartesianTrajectory::sample`] interpolates linearly in
//! position and along the shorter great arc (slerp) in orientation between the
//! neighbouring samples; before 0 it gives the first pose and after the end the
//! final pose (clamped). It allocates nothing and never panics (NaN → the first pose).

use nalgebra::{UnitQuaternion, Vector3};

use super::cartesian::Pose;
use super::quaternion_dmp::{from_rotation_vector, rotation_vector};

/// Most samples one trajectory may hold (1000 s at 1 kHz; 56 MB).
pub const MAX_SAMPLES: usize = 1_000_000;
/// Longest rollout (s).
pub const MAX_DURATION_S: f64 = 1000.0;

/// Why a rollout could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RolloutError {
    /// Duration not usable.
    #[error("rollout duration is {value} s; must be > 0 and at most {MAX_DURATION_S} s")]
    Duration {
        /// The value given.
        value: f64,
    },
    /// Sample interval not usable.
    #[error("sample interval dt is {value} s; must be a finite number > 0")]
    Dt {
        /// The value given.
        value: f64,
    },
    /// Too many samples.
    #[error(
        "{duration_s} s at dt = {dt_s} s is more than {max} samples; use a larger dt or a shorter duration"
    )]
    TooManySamples {
        /// Duration (s).
        duration_s: f64,
        /// Interval (s).
        dt_s: f64,
        /// Allowed samples.
        max: usize,
    },
    /// Start or goal has NaN or infinite components.
    #[error("the {which} pose has a non-finite component")]
    NonFinitePose {
        /// `start` or `goal`.
        which: &'static str,
    },
}

/// `a` → `b` along the shorter great arc, fraction `s` (no panic for opposite
/// quaternions, unlike nalgebra's `slerp`, which panics on an ambiguous pair).
pub fn slerp_short(
    a: &UnitQuaternion<f64>,
    b: &UnitQuaternion<f64>,
    s: f64,
) -> UnitQuaternion<f64> {
    from_rotation_vector(&(rotation_vector(&(b * a.inverse())) * s)) * a
}

/// A precomputed Cartesian trajectory (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct CartesianTrajectory {
    dt: f64,
    duration: f64,
    poses: Vec<Pose>,
    goal: Pose,
}

impl CartesianTrajectory {
    /// `poses[k]` at `k·dt`, the last at `duration`; at least one pose.
    pub(crate) fn new(dt: f64, duration: f64, poses: Vec<Pose>, goal: Pose) -> Self {
        CartesianTrajectory {
            dt,
            duration,
            poses,
            goal,
        }
    }

    /// Pose at `t` (s since the start), clamped to the first / final pose outside
    /// `[0, duration]`. Constant time, no allocation.
    #[inline]
    pub fn sample(&self, t: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let n = self.poses.len();
        let (Some(first), Some(last)) = (self.poses.first(), self.poses.last()) else {
            return (self.goal.position, self.goal.orientation);
        };
        if t.is_nan() || t <= 0.0 || n == 1 {
            return (first.position, first.orientation);
        }
        if t >= self.duration {
            return (last.position, last.orientation);
        }
        let k = ((t / self.dt) as usize).min(n - 2);
        let t0 = k as f64 * self.dt;
        let t1 = if k + 2 == n {
            self.duration
        } else {
            t0 + self.dt
        };
        let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let (a, b) = (&self.poses[k], &self.poses[k + 1]);
        (
            a.position + (b.position - a.position) * s,
            slerp_short(&a.orientation, &b.orientation, s),
        )
    }

    /// Sample interval (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Duration (s): time of the last sample.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// No samples (never the case for a trajectory made by a rollout).
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The samples.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// Time (s) of sample `k`.
    pub fn time_of(&self, k: usize) -> f64 {
        if k + 1 >= self.poses.len() {
            self.duration
        } else {
            k as f64 * self.dt
        }
    }

    /// `(t, pose)` of every sample.
    pub fn iter(&self) -> impl Iterator<Item = (f64, Pose)> + '_ {
        self.poses
            .iter()
            .enumerate()
            .map(|(k, p)| (self.time_of(k), *p))
    }

    /// The goal the DMP was attracted to.
    pub fn goal(&self) -> Pose {
        self.goal
    }

    /// The last sample (where the trajectory is clamped after its end).
    pub fn final_pose(&self) -> Pose {
        self.poses.last().copied().unwrap_or(self.goal)
    }

    /// The first sample (index, time) whose position is outside the box
    /// `[min, max]` (m), or not finite: for checks before the motion starts.
    pub fn first_outside(&self, min: &[f64; 3], max: &[f64; 3]) -> Option<(usize, f64)> {
        self.poses.iter().enumerate().find_map(|(k, p)| {
            let inside =
                p.is_finite() && (0..3).all(|i| p.position[i] >= min[i] && p.position[i] <= max[i]);
            (!inside).then(|| (k, self.time_of(k)))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traj() -> CartesianTrajectory {
        // Two segments: 0 → 1 m in x over 0.1 s, then 1 → 1.5 m over 0.05 s (short last).
        let q0 = UnitQuaternion::identity();
        let q1 = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2);
        let q2 = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3);
        let poses = vec![
            Pose::new(Vector3::zeros(), q0),
            Pose::new(Vector3::new(1.0, 0.0, 0.0), q1),
            Pose::new(Vector3::new(1.5, 0.0, 0.0), q2),
        ];
        CartesianTrajectory::new(0.1, 0.15, poses, Pose::new(Vector3::new(1.5, 0.0, 0.0), q2))
    }

    #[test]
    fn interpolates_between_samples() {
        let t = traj();
        let (p, q) = t.sample(0.05);
        assert!((p.x - 0.5).abs() < 1e-12);
        assert!((q.angle() - 0.1).abs() < 1e-12);
        // Short last segment: halfway is t = 0.125.
        let (p, q) = t.sample(0.125);
        assert!((p.x - 1.25).abs() < 1e-12);
        assert!((q.angle() - 0.25).abs() < 1e-12);
    }

    #[test]
    fn clamps_outside_and_survives_nan() {
        let t = traj();
        assert_eq!(t.sample(-1.0).0, Vector3::zeros());
        assert_eq!(t.sample(f64::NAN).0, Vector3::zeros());
        assert_eq!(t.sample(10.0).0, Vector3::new(1.5, 0.0, 0.0));
        assert_eq!(t.sample(f64::INFINITY).0, Vector3::new(1.5, 0.0, 0.0));
        assert_eq!(t.time_of(2), 0.15);
    }

    #[test]
    fn slerp_short_takes_the_shorter_way_and_never_panics() {
        let a = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1);
        let b = UnitQuaternion::new_unchecked(
            -UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3).into_inner(),
        );
        let m = slerp_short(&a, &b, 0.5);
        assert!((m.angle() - 0.2).abs() < 1e-12);
        // Opposite rotations (π apart): some unit result, no panic.
        let c = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let m = slerp_short(&UnitQuaternion::identity(), &c, 0.5);
        assert!((m.quaternion().norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn workspace_check_finds_the_first_sample_outside() {
        let t = traj();
        assert_eq!(t.first_outside(&[-1.0; 3], &[2.0; 3]), None);
        assert_eq!(
            t.first_outside(&[-1.0; 3], &[1.2, 2.0, 2.0]),
            Some((2, 0.15))
        );
    }
}
