//! Point-to-point Cartesian segments with a minimum-jerk profile (the "move to X,
//! then Y and Z" steps of paper A §4.2).
//!
//! With `τ = t/T ∈ [0, 1]`, `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` (zero velocity and
//! acceleration at both ends): `p(t) = p₀ + s Δp`, `Q(t) = exp(s θ n) Q₀` with `θ n =
//! log(Q₁ Q₀⁻¹)` (the short way), `v = ṡ Δp`, `ω = ṡ θ n`, `a = s̈ Δp`, `α = s̈ θ n`.
//! The duration is the longest of the configured minimum and `1.875 |Δp| / v_max`,
//! `1.875 θ / ω_max` (1.875 = peak of ṡ·T).

use nalgebra::{UnitQuaternion, Vector3};

use crate::control::{CartesianTarget, TrajectoryPoint};

/// A minimum-jerk segment between two poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    p0: Vector3<f64>,
    dp: Vector3<f64>,
    q0: UnitQuaternion<f64>,
    rot: Vector3<f64>,
    duration: f64,
}

impl Segment {
    /// From `(p0, q0)` to `(p1, q1)` with peak speeds `v_max` (m/s), `w_max` (rad/s) and
    /// at least `min_duration` (s).
    pub fn new(
        p0: Vector3<f64>,
        q0: UnitQuaternion<f64>,
        p1: Vector3<f64>,
        q1: UnitQuaternion<f64>,
        v_max: f64,
        w_max: f64,
        min_duration: f64,
    ) -> Self {
        let dp = p1 - p0;
        let mut dq = q1 * q0.inverse();
        if dq.w < 0.0 {
            dq = UnitQuaternion::new_unchecked(-dq.into_inner());
        }
        let rot = dq.scaled_axis();
        let duration = min_duration
            .max(1.875 * dp.norm() / v_max)
            .max(1.875 * rot.norm() / w_max);
        Segment {
            p0,
            dp,
            q0,
            rot,
            duration,
        }
    }

    /// Duration (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// End pose.
    pub fn end(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        (
            self.p0 + self.dp,
            UnitQuaternion::from_scaled_axis(self.rot) * self.q0,
        )
    }

    /// `(s, ṡ, s̈)` at `t` (s), clamped to the segment.
    fn profile(&self, t: f64) -> (f64, f64, f64) {
        let big_t = self.duration;
        let tau = (t / big_t).clamp(0.0, 1.0);
        let s = tau.powi(3) * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        if t <= 0.0 || t >= big_t {
            return (s, 0.0, 0.0);
        }
        let ds = 30.0 * tau * tau * (1.0 - tau).powi(2) / big_t;
        let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau * tau) / (big_t * big_t);
        (s, ds, dds)
    }

    /// The streamed point at segment time `t`, for robot time `robot_time_s`.
    pub fn point(&self, t: f64, robot_time_s: f64) -> TrajectoryPoint {
        let (s, ds, dds) = self.profile(t);
        TrajectoryPoint {
            target: CartesianTarget {
                position: self.p0 + self.dp * s,
                orientation: UnitQuaternion::from_scaled_axis(self.rot * s) * self.q0,
                gains: None,
            },
            linear_velocity: self.dp * ds,
            angular_velocity: self.rot * ds,
            linear_acceleration: self.dp * dds,
            angular_acceleration: self.rot * dds,
            time_s: robot_time_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_and_ends_at_rest_at_the_poses() {
        let q0 = UnitQuaternion::identity();
        let q1 = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5);
        let s = Segment::new(
            Vector3::zeros(),
            q0,
            Vector3::new(0.3, 0.0, 0.0),
            q1,
            0.3,
            1.0,
            0.2,
        );
        assert!((s.duration() - 1.875).abs() < 1e-12);
        let a = s.point(0.0, 0.0);
        let b = s.point(s.duration(), 0.0);
        assert_eq!(a.target.position, Vector3::zeros());
        assert!((b.target.position - Vector3::new(0.3, 0.0, 0.0)).norm() < 1e-12);
        assert!(b.target.orientation.angle_to(&q1) < 1e-12);
        assert_eq!(a.linear_velocity, Vector3::zeros());
        assert_eq!(b.linear_velocity, Vector3::zeros());
        // Peak speed is the limit, at mid-time.
        let mid = s.point(s.duration() / 2.0, 0.0);
        assert!((mid.linear_velocity.norm() - 0.3).abs() < 1e-9);
        // Velocity is the derivative of position.
        let h = 1e-6;
        let t = 0.7;
        let fd =
            (s.point(t + h, 0.0).target.position - s.point(t - h, 0.0).target.position) / (2.0 * h);
        assert!((fd - s.point(t, 0.0).linear_velocity).norm() < 1e-6);
        let fa =
            (s.point(t + h, 0.0).linear_velocity - s.point(t - h, 0.0).linear_velocity) / (2.0 * h);
        assert!((fa - s.point(t, 0.0).linear_acceleration).norm() < 1e-5);
    }
}
