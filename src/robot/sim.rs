//! The simulated Panda: the full rigid-body dynamics of [`PandaModel`] at 1 kHz.
//!
//! Each command `τ_c` is held for one period `h = 1 ms` (zero-order hold, as the
//! real robot does) while the state `(q, q̇)` is integrated with classical
//! fourth-order Runge–Kutta on
//!
//! `q̈ = M(q)⁻¹ (τ_c + G(q) + τ_ext − F_v q̇ − C(q,q̇) q̇ − G(q))`
//!
//! where the first `G(q)` is the robot's own gravity compensation (which the real
//! Panda adds to every command; it can be switched off to test energy
//! conservation), `τ_ext` an optional scripted external torque (a simulated hand
//! pushing the arm) and `F_v` optional viscous friction. RK4 is chosen over
//! semi-implicit Euler because its energy drift at h = 1 ms is far below what the
//! tests can notice (measured in `tests/sim_robot.rs`), at four model evaluations a step.
//!
//! Joint limits are hard stops: a joint reaching its limit is held there and its
//! velocity into the limit is removed (counted in [`SimRobot::limit_hits`]).
//! Measurement noise (joint position, torque) is drawn from a seeded RNG, so a run
//! is bit-for-bit repeatable for a given seed.

use std::time::Duration;

use rand::SeedableRng;
use rand::rngs::SmallRng;
use rand_distr::{Distribution, Normal};

use super::config::{SimConfig, SimPacing};
use super::driver::{DriverError, PERIOD_S, Pacing, RobotDriver, RobotState};
use crate::model::{JointLimits, JointVector, PandaModel};

/// A scripted external joint torque (for instance a simulated person pushing the
/// arm: `τ_ext = Jᵀ(q) F`). Called once per Runge–Kutta stage; must not allocate.
pub trait ExternalTorque: Send {
    /// External torque (Nm) at sim time `t` (s) and state `(q, q̇)`.
    fn torque(
        &mut self,
        t: f64,
        q: &JointVector,
        dq: &JointVector,
        model: &PandaModel,
    ) -> JointVector;
}

/// Options of the simulated robot.
#[derive(Debug, Clone)]
pub struct SimRobotOptions {
    /// Start posture (rad).
    pub initial_q: JointVector,
    /// Start velocity (rad/s).
    pub initial_dq: JointVector,
    /// Viscous friction per joint (Nms/rad).
    pub viscous_friction: JointVector,
    /// Joint position measurement noise, standard deviation (rad).
    pub joint_noise_std: f64,
    /// Measured torque noise, standard deviation (Nm).
    pub torque_noise_std: f64,
    /// Add G(q) to every command like the real robot (true), or not (energy tests).
    pub gravity_compensation: bool,
    /// Virtual or host-paced clock.
    pub pacing: Pacing,
    /// RNG seed.
    pub seed: u64,
}

impl SimRobotOptions {
    /// Options from the `[sim]` config section, starting at `initial_q`.
    pub fn from_config(sim: &SimConfig, initial_q: JointVector) -> Self {
        SimRobotOptions {
            initial_q,
            initial_dq: JointVector::zeros(),
            viscous_friction: JointVector::from(sim.viscous_friction),
            joint_noise_std: sim.joint_noise_std,
            torque_noise_std: sim.torque_noise_std,
            gravity_compensation: true,
            pacing: match sim.pacing {
                SimPacing::Virtual => Pacing::Virtual,
                SimPacing::Realtime => Pacing::Host,
            },
            seed: sim.seed,
        }
    }
}

/// The simulated Panda behind the [`RobotDriver`] trait.
pub struct SimRobot {
    model: PandaModel,
    limits: JointLimits,
    options: SimRobotOptions,
    q: JointVector,
    dq: JointVector,
    last_tau: JointVector,
    ticks: u64,
    limit_hits: u64,
    rng: SmallRng,
    joint_noise: Option<Normal<f64>>,
    torque_noise: Option<Normal<f64>>,
    external: Option<Box<dyn ExternalTorque>>,
}

impl std::fmt::Debug for SimRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimRobot")
            .field("q", &self.q)
            .field("dq", &self.dq)
            .field("ticks", &self.ticks)
            .finish_non_exhaustive()
    }
}

fn noise(std: f64) -> Option<Normal<f64>> {
    // A zero or invalid deviation means no noise (validated in config already).
    if std > 0.0 {
        Normal::new(0.0, std).ok()
    } else {
        None
    }
}

impl SimRobot {
    /// A simulated robot of `model` with `options`.
    pub fn new(model: PandaModel, options: SimRobotOptions) -> Self {
        let limits = *model.limits();
        SimRobot {
            q: options.initial_q,
            dq: options.initial_dq,
            last_tau: JointVector::zeros(),
            ticks: 0,
            limit_hits: 0,
            rng: SmallRng::seed_from_u64(options.seed),
            joint_noise: noise(options.joint_noise_std),
            torque_noise: noise(options.torque_noise_std),
            external: None,
            model,
            limits,
            options,
        }
    }

    /// Adds a scripted external torque (replaces any previous one).
    pub fn set_external_torque(&mut self, external: Box<dyn ExternalTorque>) {
        self.external = Some(external);
    }

    /// True joint positions (no measurement noise).
    pub fn true_q(&self) -> JointVector {
        self.q
    }

    /// True joint velocities.
    pub fn true_dq(&self) -> JointVector {
        self.dq
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.ticks as f64 * PERIOD_S
    }

    /// How often a joint hit its hard limit.
    pub fn limit_hits(&self) -> u64 {
        self.limit_hits
    }

    /// The model the sim integrates.
    pub fn model(&self) -> &PandaModel {
        &self.model
    }

    /// Total mechanical energy KE + PE (J): constant with zero torque, no friction and
    /// no gravity compensation.
    pub fn energy(&self) -> f64 {
        self.model.kinetic_energy(&self.q, &self.dq) + self.model.potential_energy(&self.q)
    }

    fn acceleration(
        &mut self,
        t: f64,
        q: &JointVector,
        dq: &JointVector,
        tau_c: &JointVector,
    ) -> JointVector {
        let tau = tau_c - self.options.viscous_friction.component_mul(dq);
        let external = self
            .external
            .as_mut()
            .map(|ext| ext.torque(t, q, dq, &self.model))
            .filter(|e| e.iter().all(|v| v.is_finite()));
        // τ + G(q) + τ_ext, G from the forward dynamics' own kinematics pass.
        self.model.forward_dynamics_with(
            q,
            dq,
            &tau,
            self.options.gravity_compensation,
            external.as_ref(),
        )
    }

    /// Advances the dynamics by one period under the torque `tau_c`.
    fn integrate(&mut self, tau_c: &JointVector) {
        let h = PERIOD_S;
        let t = self.time_s();
        let (q0, v0) = (self.q, self.dq);
        let a1 = self.acceleration(t, &q0, &v0, tau_c);
        let (q2, v2) = (q0 + v0 * (h / 2.0), v0 + a1 * (h / 2.0));
        let a2 = self.acceleration(t + h / 2.0, &q2, &v2, tau_c);
        let (q3, v3) = (q0 + v2 * (h / 2.0), v0 + a2 * (h / 2.0));
        let a3 = self.acceleration(t + h / 2.0, &q3, &v3, tau_c);
        let (q4, v4) = (q0 + v3 * h, v0 + a3 * h);
        let a4 = self.acceleration(t + h, &q4, &v4, tau_c);
        let mut q = q0 + (v0 + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
        let mut dq = v0 + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        for i in 0..q.len() {
            if q[i] < self.limits.q_min[i] {
                q[i] = self.limits.q_min[i];
                dq[i] = dq[i].max(0.0);
                self.limit_hits += 1;
            } else if q[i] > self.limits.q_max[i] {
                q[i] = self.limits.q_max[i];
                dq[i] = dq[i].min(0.0);
                self.limit_hits += 1;
            }
        }
        self.q = q;
        self.dq = dq;
        self.ticks += 1;
    }
}

impl RobotDriver for SimRobot {
    fn name(&self) -> &str {
        "sim"
    }

    fn pacing(&self) -> Pacing {
        self.options.pacing
    }

    fn read_state(&mut self) -> Result<RobotState, DriverError> {
        let mut q = self.q;
        if let Some(n) = self.joint_noise {
            for v in q.iter_mut() {
                *v += n.sample(&mut self.rng);
            }
        }
        let mut tau_measured = self.last_tau;
        if self.options.gravity_compensation {
            tau_measured += self.model.gravity(&self.q);
        }
        if let Some(n) = self.torque_noise {
            for v in tau_measured.iter_mut() {
                *v += n.sample(&mut self.rng);
            }
        }
        Ok(RobotState {
            q,
            dq: self.dq,
            tau_measured,
            time: Duration::from_micros(self.ticks * 1000),
        })
    }

    fn send_torque(&mut self, tau: &JointVector) -> Result<(), DriverError> {
        if !tau.iter().all(|v| v.is_finite()) {
            // The real robot rejects such a command too; the arm keeps the last one.
            return Err(DriverError::CommandRejected("non-finite torque"));
        }
        self.last_tau = *tau;
        self.integrate(tau);
        Ok(())
    }
}
