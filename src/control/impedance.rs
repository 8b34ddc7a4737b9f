//! Cartesian impedance control (paper A eq. 15, SPEC §8) with a null-space posture term.
//!
//! ```text
//! τ = Jᵀ (Λ (ẍ_d − J̇ q̇) − K x̃ − B (J q̇ − ẋ_d)) + N (k_ns (q_ns − q) − 2√k_ns q̇) + C(q, q̇) q̇
//! Λ = (J M⁻¹ Jᵀ)⁻¹                             (task-space inertia)
//! K = diag(Kt·I₃, Kr·I₃)   [N/m, Nm/rad]     B = diag(Bt·I₃, Br·I₃)   [Ns/m, Nms/rad]
//! N = I₇ − Jᵀ (J⁺)ᵀ,  J⁺ = Jᵀ (J Jᵀ + λ²I)⁻¹      (damped pseudo-inverse)
//! ```
//!
//! `x̃ = [p − p_d; e_o]` is the pose error in the base frame. The orientation error
//! `e_o` is the vector part of the error quaternion: with `Q` the measured and `Q_d`
//! the desired orientation, `Q` is first sign-flipped when `Q · Q_d < 0` (both
//! represent the same rotation; the flip takes the short way), then
//! `e_o = −R(Q) · vec(Q⁻¹ Q_d)`, as franka_ros' example controller does.
//! Gravity is left to the robot, which adds `G(q)` itself.
//!
//! `ẋ_d`, `ẍ_d` are the desired twist and its rate: zero for a set-point (then the
//! law is exactly paper A eq. 15), the trajectory's velocity and acceleration when
//! following a streamed trajectory ([`ImpedanceController::follow`]), so neither the
//! damping term nor the arm's inertia drags it behind a moving target.
//!
//! A new target or new gains never make the torque jump: every tick the
//! controller's internal target and gains move a fraction `a` (config
//! `target_smoothing`, 0.005 by default) of the way to the commanded ones,
//! a first-order filter with time constant ≈ 1 ms / a (200 ms). Orientation is
//! filtered by slerp.
//!
//! Units: SI throughout; torques in Nm; everything is fixed-size and allocation-free.

use nalgebra::{Matrix6, SMatrix, UnitQuaternion, Vector3, Vector6};

use super::config::ImpedanceConfig;
use crate::model::{JointVector, ModelTerms};

/// Stiffness and damping of the impedance law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImpedanceGains {
    /// Kt (N/m).
    pub translational_stiffness: f64,
    /// Kr (Nm/rad).
    pub rotational_stiffness: f64,
    /// Bt (Ns/m).
    pub translational_damping: f64,
    /// Br (Nms/rad).
    pub rotational_damping: f64,
    /// Null-space posture stiffness (Nm/rad).
    pub nullspace_stiffness: f64,
}

impl ImpedanceGains {
    /// Gains from the `[control.impedance]` section.
    pub fn from_config(c: &ImpedanceConfig) -> Self {
        ImpedanceGains {
            translational_stiffness: c.translational_stiffness,
            rotational_stiffness: c.rotational_stiffness,
            translational_damping: c.translational_damping,
            rotational_damping: c.rotational_damping,
            nullspace_stiffness: c.nullspace_stiffness,
        }
    }

    /// True when every gain is finite and non-negative.
    pub fn is_valid(&self) -> bool {
        [
            self.translational_stiffness,
            self.rotational_stiffness,
            self.translational_damping,
            self.rotational_damping,
            self.nullspace_stiffness,
        ]
        .iter()
        .all(|g| g.is_finite() && *g >= 0.0)
    }

    fn blend(&self, toward: &ImpedanceGains, a: f64) -> ImpedanceGains {
        let f = |x: f64, y: f64| x + a * (y - x);
        ImpedanceGains {
            translational_stiffness: f(
                self.translational_stiffness,
                toward.translational_stiffness,
            ),
            rotational_stiffness: f(self.rotational_stiffness, toward.rotational_stiffness),
            translational_damping: f(self.translational_damping, toward.translational_damping),
            rotational_damping: f(self.rotational_damping, toward.rotational_damping),
            nullspace_stiffness: f(self.nullspace_stiffness, toward.nullspace_stiffness),
        }
    }
}

/// A Cartesian set-point for the controlled frame, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianTarget {
    /// Position (m).
    pub position: Vector3<f64>,
    /// Orientation.
    pub orientation: UnitQuaternion<f64>,
    /// Gains to use; `None` = the configured ones.
    pub gains: Option<ImpedanceGains>,
}

impl CartesianTarget {
    /// True when position, orientation and gains are finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().all(|v| v.is_finite())
            && self.orientation.coords.iter().all(|v| v.is_finite())
            && self.gains.is_none_or(|g| g.is_valid())
    }
}

/// Pose error `x̃ = [p − p_d; e_o]` (m, rad-ish: `e_o` is a quaternion vector part,
/// `sin(θ/2)` times the axis, in the base frame).
pub fn pose_error(
    position: &Vector3<f64>,
    orientation: &UnitQuaternion<f64>,
    target_position: &Vector3<f64>,
    target_orientation: &UnitQuaternion<f64>,
) -> Vector6<f64> {
    let mut q = *orientation.quaternion();
    let qd = target_orientation.quaternion();
    if q.coords.dot(&qd.coords) < 0.0 {
        q = -q;
    }
    // Q⁻¹ Q_d for a unit quaternion: conjugate times Q_d.
    let e = q.conjugate() * qd;
    let rot = UnitQuaternion::new_unchecked(q).to_rotation_matrix();
    let e_o = -(rot * e.vector());
    let e_p = position - target_position;
    Vector6::new(e_p.x, e_p.y, e_p.z, e_o.x, e_o.y, e_o.z)
}

/// The impedance controller's state: the smoothed target and gains.
#[derive(Debug, Clone)]
pub struct ImpedanceController {
    configured: ImpedanceGains,
    gains: ImpedanceGains,
    commanded: CartesianTarget,
    position: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
    posture: JointVector,
    smoothing: f64,
    desired_twist: Vector6<f64>,
    desired_acceleration: Vector6<f64>,
    following: bool,
}

/// Largest jump (m) between a followed trajectory point and the current internal
/// target that is taken directly; farther points are approached through the filter.
pub const FOLLOW_MAX_JUMP_M: f64 = 0.01;
/// Same for orientation (rad).
pub const FOLLOW_MAX_JUMP_RAD: f64 = 0.05;

/// Largest move of the internal target per tick while catching up with a far stream (m).
pub const CATCH_UP_M: f64 = 0.00025;
/// Same for orientation (rad).
pub const CATCH_UP_RAD: f64 = 0.0025;

/// Damping of the pseudo-inverse near singularities (λ² in `J Jᵀ + λ² I`).
const PINV_DAMPING: f64 = 1e-4;

impl ImpedanceController {
    /// A controller with the configured gains, null-space posture `posture` and the
    /// target at `position`/`orientation` (call with the current pose: no jump at start).
    pub fn new(
        config: &ImpedanceConfig,
        posture: JointVector,
        position: Vector3<f64>,
        orientation: UnitQuaternion<f64>,
    ) -> Self {
        let gains = ImpedanceGains::from_config(config);
        ImpedanceController {
            configured: gains,
            gains,
            commanded: CartesianTarget {
                position,
                orientation,
                gains: None,
            },
            position,
            orientation,
            posture,
            smoothing: config.target_smoothing,
            desired_twist: Vector6::zeros(),
            desired_acceleration: Vector6::zeros(),
            following: false,
        }
    }

    /// Puts the internal and commanded target at a pose at once (only when the arm is
    /// at that pose, e.g. when tracking starts).
    pub fn reset_target(&mut self, position: Vector3<f64>, orientation: UnitQuaternion<f64>) {
        self.position = position;
        self.orientation = orientation;
        self.commanded = CartesianTarget {
            position,
            orientation,
            gains: None,
        };
        self.gains = self.configured;
    }

    /// Sets the commanded target; the internal one moves towards it tick by tick.
    /// A non-finite target is ignored (the safety layer counts it).
    pub fn set_target(&mut self, target: &CartesianTarget) {
        if target.is_finite() {
            self.commanded = *target;
            self.desired_twist = Vector6::zeros();
            self.desired_acceleration = Vector6::zeros();
            self.following = false;
        }
    }

    /// Follows a point of a smooth trajectory with its twist `[v; ω]` (m/s, rad/s, base
    /// frame) and the acceleration term `ẍ_d − J̇ q̇` (m/s², rad/s²; the loop computes
    /// `J̇ q̇`): the internal target is set to it directly (no filter lag) when it is
    /// within [`FOLLOW_MAX_JUMP_M`] / [`FOLLOW_MAX_JUMP_RAD`] of the current internal
    /// target; otherwise the internal target moves towards it by at most
    /// [`CATCH_UP_M`] / [`CATCH_UP_RAD`] per tick, with no feed-forward, so a far point
    /// never makes the torque jump.
    /// Returns whether it was taken directly. Non-finite input is ignored.
    pub fn follow(
        &mut self,
        target: &CartesianTarget,
        twist: &Vector6<f64>,
        acceleration: &Vector6<f64>,
    ) -> bool {
        if !target.is_finite()
            || !twist
                .iter()
                .chain(acceleration.iter())
                .all(|v| v.is_finite())
        {
            return false;
        }
        let jump = (target.position - self.position).norm();
        let turn = self.orientation.angle_to(&target.orientation);
        self.commanded = *target;
        if jump <= FOLLOW_MAX_JUMP_M && turn <= FOLLOW_MAX_JUMP_RAD {
            self.position = target.position;
            self.orientation = target.orientation;
            self.desired_twist = *twist;
            self.desired_acceleration = *acceleration;
            self.following = true;
            true
        } else {
            // Catch up at a bounded rate (CATCH_UP_M / CATCH_UP_RAD per tick, i.e.
            // 0.25 m/s and 2.5 rad/s) rather than through the slow target filter, so a
            // moving stream is joined again within a few tens of ticks.
            let step = (target.position - self.position).cap_magnitude(CATCH_UP_M);
            self.position += step;
            let frac = if turn > 0.0 {
                (CATCH_UP_RAD / turn).min(1.0)
            } else {
                1.0
            };
            self.orientation = self.orientation.slerp(&target.orientation, frac);
            self.desired_twist = Vector6::zeros();
            self.desired_acceleration = Vector6::zeros();
            self.following = true;
            false
        }
    }

    /// Replaces the configured gains (`graspd ctl set`); the gains in use move to them
    /// through the same first-order filter as a new target's (module doc), so the torque
    /// never jumps. Invalid gains are ignored.
    pub fn set_configured_gains(&mut self, gains: &ImpedanceGains) {
        if gains.is_valid() {
            self.configured = *gains;
        }
    }

    /// The commanded target.
    pub fn commanded(&self) -> &CartesianTarget {
        &self.commanded
    }

    /// The smoothed target actually controlled to this tick.
    pub fn current_target(&self) -> (Vector3<f64>, UnitQuaternion<f64>) {
        (self.position, self.orientation)
    }

    /// The smoothed gains in use this tick.
    pub fn current_gains(&self) -> &ImpedanceGains {
        &self.gains
    }

    /// One control step: advances the target filter and returns the command torque
    /// (Nm, gravity excluded) for the state `(q, q̇)` with its model `terms`.
    pub fn step(&mut self, q: &JointVector, dq: &JointVector, terms: &ModelTerms) -> JointVector {
        let a = self.smoothing;
        if !self.following {
            self.position += (self.commanded.position - self.position) * a;
            self.orientation = self.orientation.slerp(&self.commanded.orientation, a);
        }
        let goal_gains = self.commanded.gains.unwrap_or(self.configured);
        self.gains = self.gains.blend(&goal_gains, a);
        compute_torque(
            &self.gains,
            &self.position,
            &self.orientation,
            &self.desired_twist,
            &self.desired_acceleration,
            &self.posture,
            q,
            dq,
            terms,
        )
    }
}

/// The control law of the module doc for given gains, target and desired twist (pure function).
#[allow(clippy::too_many_arguments)]
pub fn compute_torque(
    gains: &ImpedanceGains,
    target_position: &Vector3<f64>,
    target_orientation: &UnitQuaternion<f64>,
    desired_twist: &Vector6<f64>,
    desired_acceleration: &Vector6<f64>,
    posture: &JointVector,
    q: &JointVector,
    dq: &JointVector,
    terms: &ModelTerms,
) -> JointVector {
    let j = &terms.jacobian;
    let position = terms.pose.translation.vector;
    let error = pose_error(
        &position,
        &terms.pose.rotation,
        target_position,
        target_orientation,
    );
    let velocity = j * dq - desired_twist;
    let mut k = Vector6::zeros();
    let mut b = Vector6::zeros();
    for i in 0..3 {
        k[i] = gains.translational_stiffness;
        k[i + 3] = gains.rotational_stiffness;
        b[i] = gains.translational_damping;
        b[i + 3] = gains.rotational_damping;
    }
    let wrench = -(k.component_mul(&error)) - b.component_mul(&velocity);
    let mut tau_task = j.transpose() * wrench;
    if desired_acceleration.iter().any(|a| *a != 0.0) {
        // Λ ẍ_d with Λ = (J M⁻¹ Jᵀ)⁻¹; M is symmetric positive definite (fixed-size Cholesky).
        if let Some(chol) = terms.mass.cholesky() {
            let minv_jt: SMatrix<f64, 7, 6> = chol.solve(&j.transpose());
            let inv_lambda: Matrix6<f64> = j * minv_jt + Matrix6::identity() * PINV_DAMPING;
            if let Some(lambda) = inv_lambda.try_inverse() {
                tau_task += j.transpose() * (lambda * desired_acceleration);
            }
        }
    }

    // Null space of the task: N = I − Jᵀ (J⁺)ᵀ with J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹.
    let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * PINV_DAMPING;
    let tau_null = match jjt.try_inverse() {
        Some(inv) => {
            let j_pinv: SMatrix<f64, 7, 6> = j.transpose() * inv;
            let n = SMatrix::<f64, 7, 7>::identity() - j.transpose() * j_pinv.transpose();
            let k_ns = gains.nullspace_stiffness;
            n * ((posture - q) * k_ns - dq * (2.0 * k_ns.sqrt()))
        }
        // Cannot happen for λ² > 0 (J Jᵀ + λ² I is positive definite); no posture term then.
        None => JointVector::zeros(),
    };
    tau_task + tau_null + terms.coriolis
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn orientation_error_is_the_short_way_and_sign_invariant() {
        let p = Vector3::zeros();
        let target = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3);
        let now = UnitQuaternion::identity();
        let e1 = pose_error(&p, &now, &p, &target);
        // Same rotation, quaternion negated: same error.
        let neg = UnitQuaternion::new_unchecked(-*now.quaternion());
        let e2 = pose_error(&p, &neg, &p, &target);
        assert!((e1 - e2).norm() < 1e-12);
        // Error points from target to current: −sin(θ/2) about +z.
        assert!((e1[5] + (0.15f64).sin()).abs() < 1e-12, "{e1}");
        assert!(e1.fixed_rows::<3>(0).norm() < 1e-15);
        // Near π the flip keeps the magnitude ≤ sin(π/2).
        let far = UnitQuaternion::from_euler_angles(0.0, 0.0, PI - 0.01);
        assert!(pose_error(&p, &now, &p, &far).norm() <= 1.0 + 1e-12);
    }

    #[test]
    fn position_error_is_current_minus_target() {
        let o = UnitQuaternion::identity();
        let e = pose_error(
            &Vector3::new(0.1, 0.2, 0.3),
            &o,
            &Vector3::new(0.0, 0.2, 0.5),
            &o,
        );
        assert!((e - Vector6::new(0.1, 0.0, -0.2, 0.0, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn follow_takes_near_points_directly_and_joins_far_ones_at_a_bounded_rate() {
        let mut c = ImpedanceController::new(
            &ImpedanceConfig::default(),
            JointVector::zeros(),
            Vector3::new(0.4, 0.0, 0.4),
            UnitQuaternion::identity(),
        );
        let twist = Vector6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.2);
        let near = CartesianTarget {
            position: Vector3::new(0.405, 0.0, 0.4),
            orientation: UnitQuaternion::identity(),
            gains: None,
        };
        assert!(c.follow(&near, &twist, &Vector6::zeros()));
        assert_eq!(c.current_target().0, near.position);
        let far = CartesianTarget {
            position: Vector3::new(0.5, 0.0, 0.4),
            ..near
        };
        assert!(!c.follow(&far, &twist, &Vector6::zeros()));
        let moved = c.current_target().0 - near.position;
        assert!(
            (moved.norm() - CATCH_UP_M).abs() < 1e-12 && moved.x > 0.0,
            "far point not taken at once, only approached: {moved}"
        );
        let nan = Vector6::from_element(f64::NAN);
        assert!(!c.follow(&near, &nan, &Vector6::zeros()));
    }

    #[test]
    fn gains_blend_moves_a_fraction() {
        let a = ImpedanceGains::from_config(&ImpedanceConfig::default());
        let mut b = a;
        b.translational_stiffness = 0.0;
        let c = a.blend(&b, 0.1);
        assert!((c.translational_stiffness - 525.0 * 0.9).abs() < 1e-9);
        assert_eq!(c.rotational_stiffness, a.rotational_stiffness);
    }
}
