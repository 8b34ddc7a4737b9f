//! Rigid-body model of the Franka Emika Panda: kinematics and dynamics of
//! `M(q) q̈ + C(q, q̇) q̇ + G(q) = τ` (paper A, eq. 14; SPEC §8).
//!
//! The model is read from a URDF (the embedded `models/panda.urdf` by default,
//! see `models/README.md`) with `urdf-rs`: the chain `panda_link0 →
//! panda_joint1 … panda_joint7` (revolute). Bodies fixed after link 7 (`panda_link8`,
//! `panda_hand`) and the two prismatic fingers, taken at q_finger = 0, are lumped
//! into link 7's inertia, as the real robot treats its end-effector load.
//!
//! # Conventions
//! SI units (m, rad, kg, s, N, Nm). Base frame `panda_link0`; gravity
//! [`GRAVITY`] = `(0, 0, −9.81)` m/s². Frames: [`Frame::Flange`] = `panda_link8`
//! (0.107 m along link 7's z), [`Frame::Hand`] = flange rotated −π/4 about z,
//! [`Frame::Tcp`] = hand + 0.1034 m along z. The geometric [`Jacobian`] maps q̇ to
//! `[v; ω]` of the frame's origin, linear rows first, base-frame axes:
//! column i = `[z_i × (p_e − p_i); z_i]` (z_i, p_i: axis and origin of joint i).
//! Poses are `Isometry3` with a `UnitQuaternion` rotation.
//!
//! # Algorithms (all in base-frame coordinates)
//! Forward kinematics: `R_i = R_{i−1} R_tree,i Rz(q_i)`, `p_i = p_{i−1} + R_{i−1} t_tree,i`.
//! Link i has mass m_i, centre c_i and inertia about it `I_i = R_i I_i^local R_iᵀ`.
//!
//! **RNEA** (Featherstone 2008, ch. 5; Craig 2005, §6.5), forward recursion with
//! `d_i = p_i − p_{i−1}`, `r_i = c_i − p_i`, base linear acceleration `a_0 = −g`:
//! ```text
//! a_i  = a_{i−1} + α_{i−1} × d_i + ω_{i−1} × (ω_{i−1} × d_i)      (joint-i origin)
//! ω_i  = ω_{i−1} + z_i q̇_i
//! α_i  = α_{i−1} + z_i q̈_i + ω_{i−1} × z_i q̇_i
//! a_ci = a_i + α_i × r_i + ω_i × (ω_i × r_i)
//! F_i  = m_i a_ci,   N_i = I_i α_i + ω_i × (I_i ω_i)
//! ```
//! backward recursion (force and moment about the base origin of links i..7):
//! `f_i = F_i + f_{i+1}`, `n_i = N_i + c_i × F_i + n_{i+1}`, `τ_i = z_iᵀ (n_i − p_i × f_i)`.
//! `C(q, q̇) q̇` is RNEA with q̈ = 0 and g = 0; inverse dynamics is RNEA with all terms.
//!
//! **Gravity**: `G_i = z_iᵀ ((h_i − m_i^c p_i) × (−g))` with the composite mass
//! `m_i^c = Σ_{j≥i} m_j` and first moment `h_i = Σ_{j≥i} m_j c_j`.
//!
//! **CRBA** (composite rigid body): the spatial inertia of links i..7 about the
//! base origin is `I_i^c = [[Ī_i, [h_i]ₓ], [[h_i]ₓᵀ, m_i^c 1]]`, with
//! `Ī_i = Σ_{j≥i} (I_j + m_j [c_j]ₓᵀ[c_j]ₓ)`; the motion subspace of joint j is
//! `S_j = (z_j, p_j × z_j)`; `M_ij = M_ji = S_iᵀ I_j^c S_j` for i ≤ j.
//!
//! **Forward dynamics**: `q̈ = M⁻¹ (τ − C q̇ − G)` via the Cholesky factor of M.
//!
//! # Why hand-written
//! The 1 kHz control loop evaluates these terms every tick and must not allocate
//! (a counting-allocator test checks it). Written on fixed-size nalgebra types
//! (`Matrix3`, `Vector3`, `SMatrix<f64, 7, 7>`, stack Cholesky) the whole set
//! ([`PandaModel::terms`]) shares one forward-kinematics pass and needs no
//! workspace object or runtime-size buffers. `dynibo` (which the data README reports
//! matched Pinocchio on this URDF) is kept as a dev-dependency and used as the
//! independent reference in `tests/model_reference.rs`.

mod dynamics;
mod panda;
mod urdf;

#[cfg(test)]
mod tests;

pub use panda::{ModelError, PandaModel};

use nalgebra::{Isometry3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

/// Gravitational acceleration in the base frame (m/s²).
pub const GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// Number of arm joints.
pub const DOF: usize = 7;

/// A joint-space vector (rad, rad/s, Nm …).
pub type JointVector = SVector<f64, DOF>;
/// Geometric Jacobian, linear rows first, base-frame axes.
pub type Jacobian = SMatrix<f64, 6, DOF>;
/// Joint-space mass matrix.
pub type MassMatrix = SMatrix<f64, DOF, DOF>;

/// The URDF shipped with the project (Franka's description, Apache-2.0, see `models/README.md`).
pub const EMBEDDED_PANDA_URDF: &str = include_str!("../../models/panda.urdf");

/// Frames the model can evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Frame {
    /// `panda_link8`, the flange.
    Flange,
    /// `panda_hand`: flange rotated −π/4 about z.
    Hand,
    /// `panda_hand_tcp`: hand + 0.1034 m along z (Franka's default end-effector frame).
    #[default]
    Tcp,
}

impl Frame {
    /// The frame's name as used on the command line and in config files.
    pub fn as_str(self) -> &'static str {
        match self {
            Frame::Flange => "flange",
            Frame::Hand => "hand",
            Frame::Tcp => "tcp",
        }
    }
}

/// Joint limits of the arm, per joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad).
    pub q_min: JointVector,
    /// Upper position limit (rad).
    pub q_max: JointVector,
    /// Velocity limit (rad/s).
    pub qd_max: JointVector,
    /// Torque limit (Nm).
    pub tau_max: JointVector,
}

impl JointLimits {
    /// The Panda's documented limits (Franka's datasheet; `shared/data/panda/README.md`).
    pub fn panda() -> Self {
        JointLimits {
            q_min: JointVector::from([
                -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
            ]),
            q_max: JointVector::from([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]),
            qd_max: JointVector::from([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
            tau_max: JointVector::from([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]),
        }
    }
}

/// Franka's "ready" posture (rad): `[0, −π/4, 0, −3π/4, 0, π/2, π/4]`.
pub const PANDA_READY_Q: [f64; 7] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

/// Documented torque-rate limit of the Panda (Nm/s), libfranka's `kMaxTorqueRate`.
pub const PANDA_TORQUE_RATE_LIMIT: f64 = 1000.0;

/// Everything the control law needs at one tick, evaluated together so shared
/// sub-results (link transforms) are computed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelTerms {
    /// Pose of the requested frame in the base frame.
    pub pose: Isometry3<f64>,
    /// Geometric Jacobian of that frame.
    pub jacobian: Jacobian,
    /// Mass matrix M(q).
    pub mass: MassMatrix,
    /// Coriolis and centrifugal torques C(q, q̇) q̇.
    pub coriolis: JointVector,
    /// Gravity torques G(q).
    pub gravity: JointVector,
}
