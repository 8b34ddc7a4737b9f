//! The hand's contact wrench reaches the simulated arm: the physics step stores the
//! wrench of the world on the hand at the TCP, `w = [F; M]`, and the simulated robot adds
//! `τ_ext = J(q)ᵀ w` (J the TCP's geometric Jacobian, linear rows first) to its dynamics
//! at every Runge–Kutta stage. The two sides share six `f64`s through atomics (no lock,
//! no allocation); in the batch trial both run in one thread, one step apart.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::{Vector3, Vector6};

use crate::model::{Frame, JointVector, PandaModel};
use crate::robot::ExternalTorque;

/// The latest wrench of the world on the hand (written by the physics).
#[derive(Debug, Clone, Default)]
pub struct HandWrench {
    cells: Arc<[AtomicU64; 6]>,
}

impl HandWrench {
    /// A zero wrench.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stores force `f` (N) and moment `m` about the TCP (Nm), base frame. Non-finite
    /// values store zero.
    pub fn set(&self, f: &Vector3<f64>, m: &Vector3<f64>) {
        let ok = f.iter().chain(m.iter()).all(|v| v.is_finite());
        for (i, v) in f.iter().chain(m.iter()).enumerate() {
            let v = if ok { *v } else { 0.0 };
            self.cells[i].store(v.to_bits(), Ordering::Relaxed);
        }
    }

    /// The stored wrench `[F; M]`.
    pub fn get(&self) -> Vector6<f64> {
        Vector6::from_fn(|i, _| f64::from_bits(self.cells[i].load(Ordering::Relaxed)))
    }

    /// The robot-side reader: an [`ExternalTorque`] for [`crate::robot::SimRobot`].
    pub fn torque_source(&self) -> ContactTorque {
        ContactTorque {
            wrench: self.clone(),
        }
    }
}

/// `τ_ext = J(q)ᵀ w` from the stored hand wrench.
#[derive(Debug, Clone)]
pub struct ContactTorque {
    wrench: HandWrench,
}

impl ExternalTorque for ContactTorque {
    fn torque(
        &mut self,
        _t: f64,
        q: &JointVector,
        _dq: &JointVector,
        model: &PandaModel,
    ) -> JointVector {
        let w = self.wrench.get();
        if w.iter().all(|v| *v == 0.0) {
            return JointVector::zeros();
        }
        model.jacobian(q, Frame::Tcp).transpose() * w
    }
}
