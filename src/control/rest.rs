//! Bringing the arm to rest and holding it there (the loop's safe state).
//!
//! Phase 1, braking: `τ = −D q̇ + C(q, q̇) q̇` (pure joint damping, `D` from
//! `control.safety.rest_damping`) until every joint is slower than
//! [`STILL_VELOCITY`]. Phase 2, holding: the posture where the arm came to rest
//! is held with `τ = K (q_hold − q) − D q̇ + C q̇`. The robot compensates gravity,
//! so this keeps the arm still without knowing any Cartesian target.

use crate::model::JointVector;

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

    /// One step: torque (Nm, gravity excluded) for the state and its Coriolis vector.
    pub fn step(
        &mut self,
        q: &JointVector,
        dq: &JointVector,
        coriolis: &JointVector,
    ) -> JointVector {
        if self.hold.is_none() && dq.amax() < STILL_VELOCITY {
            self.hold = Some(*q);
        }
        let mut tau = coriolis - dq * self.damping;
        if let Some(hold) = &self.hold {
            tau += (hold - q) * self.stiffness;
        }
        tau
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brakes_then_holds_where_it_stopped() {
        let mut r = RestController::new(10.0, 40.0);
        let q = JointVector::from_element(0.1);
        let tau = r.step(&q, &JointVector::from_element(0.5), &JointVector::zeros());
        assert!(!r.is_holding());
        assert!((tau - JointVector::from_element(-5.0)).amax() < 1e-12);
        r.step(&q, &JointVector::zeros(), &JointVector::zeros());
        assert!(r.is_holding());
        let pushed = JointVector::from_element(0.11);
        let tau = r.step(&pushed, &JointVector::zeros(), &JointVector::zeros());
        assert!(
            (tau - JointVector::from_element(-0.4)).amax() < 1e-12,
            "{tau}"
        );
    }
}
