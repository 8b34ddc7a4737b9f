//! Bringing the arm to rest and holding it there (the loop's safe state).
//!
//! Phase 1, braking: `τ = −D q̇ + C(q, q̇) q̇` (pure joint damping, `D` from
//! `control.safety.rest_damping`) until every joint is slower than
//! [`STILL_VELOCITY`]. Phase 2, holding: the posture where the arm came to rest
//! is held with `τ = K (q_hold − q) − D q̇ + C q̇`. The robot compensates gravity,
//! so this keeps the arm still without knowing any Cartesian target.
//!
//! Discrete time: a damping torque held for one period `h` changes a joint's velocity by
//! `q̇ ← q̇ (1 − D h / M_ii)`. Where `D h / M_ii > 1` the velocity flips sign every tick,
//! and against the torque rate limit (1 Nm per tick) that can sustain a limit cycle
//! instead of stopping (seen on joint 7, `M_77` ≈ 0.0067 kg m², with `D` = 10 Nms/rad:
//! ±0.05 rad/s for ever). So each joint's damping is capped,
//! `D_i = min(D, M_ii / (2 h))`: a tick removes at most half of the joint's velocity.

use crate::model::JointVector;
use crate::robot::PERIOD_S;

/// Joint speed (rad/s) below which the arm counts as still.
pub const STILL_VELOCITY: f64 = 0.01;

/// Braking then holding controller.
#[derive(Debug, Clone)]
pub struct RestController {
    damping: f64,
    stiffness: f64,
    hold: Option<JointVector>,
}

impl RestController {
    /// Joint damping `D` (Nms/rad) and holding stiffness `K` (Nm/rad).
    pub fn new(damping: f64, stiffness: f64) -> Self {
        RestController {
            damping,
            stiffness,
            hold: None,
        }
    }

    /// Forgets the hold posture (a new rest episode starts with braking).
    pub fn reset(&mut self) {
        self.hold = None;
    }

    /// True once the arm came to rest and its posture is held.
    pub fn is_holding(&self) -> bool {
        self.hold.is_some()
    }

    /// The held posture, once holding.
    pub fn hold_posture(&self) -> Option<&JointVector> {
        self.hold.as_ref()
    }

    /// One step: torque (Nm, gravity excluded) for the state, its Coriolis vector and
    /// the diagonal of the mass matrix `M_ii` (kg m², caps the damping: see the module doc).
    pub fn step(
        &mut self,
        q: &JointVector,
        dq: &JointVector,
        coriolis: &JointVector,
        inertia: &JointVector,
    ) -> JointVector {
        if self.hold.is_none() && dq.amax() < STILL_VELOCITY {
            self.hold = Some(*q);
        }
        let damping = inertia.map(|m| {
            let cap = m / (2.0 * PERIOD_S);
            if cap.is_finite() && cap > 0.0 {
                self.damping.min(cap)
            } else {
                self.damping
            }
        });
        let mut tau = coriolis - dq.component_mul(&damping);
        if let Some(hold) = &self.hold {
            tau += (hold - q) * self.stiffness;
        }
        tau
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heavy() -> JointVector {
        JointVector::from_element(1.0)
    }

    #[test]
    fn brakes_then_holds_where_it_stopped() {
        let mut r = RestController::new(10.0, 40.0);
        let q = JointVector::from_element(0.1);
        let tau = r.step(
            &q,
            &JointVector::from_element(0.5),
            &JointVector::zeros(),
            &heavy(),
        );
        assert!(!r.is_holding());
        assert!((tau - JointVector::from_element(-5.0)).amax() < 1e-12);
        r.step(&q, &JointVector::zeros(), &JointVector::zeros(), &heavy());
        assert!(r.is_holding());
        let pushed = JointVector::from_element(0.11);
        let tau = r.step(
            &pushed,
            &JointVector::zeros(),
            &JointVector::zeros(),
            &heavy(),
        );
        assert!(
            (tau - JointVector::from_element(-0.4)).amax() < 1e-12,
            "{tau}"
        );
    }

    #[test]
    fn a_light_joint_is_damped_without_overshoot() {
        // Joint 7 of the Panda: M_77 ≈ 0.0067 kg m². D = 10 would flip its velocity each
        // tick (1 − 10·0.001/0.0067 = −0.49); capped, a tick halves it.
        let mut r = RestController::new(10.0, 40.0);
        let mut inertia = heavy();
        inertia[6] = 0.0067;
        let mut dq = JointVector::zeros();
        dq[6] = 0.05;
        let tau = r.step(&JointVector::zeros(), &dq, &JointVector::zeros(), &inertia);
        let after = dq[6] + tau[6] * 0.001 / inertia[6];
        assert!((after - 0.025).abs() < 1e-9, "{after}");
        assert!((tau[5]).abs() < 1e-12);
        // Heavy joints keep the configured damping.
        dq[0] = 0.1;
        let tau = r.step(&JointVector::zeros(), &dq, &JointVector::zeros(), &inertia);
        assert!((tau[0] + 1.0).abs() < 1e-12);
    }
}
