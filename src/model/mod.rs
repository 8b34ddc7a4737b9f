//! Rigid-body model of the Franka Emika Panda: kinematics and dynamics of
//! `M(q) q̈ + C(q, q̇) q̇ + G(q) = τ` (paper A, eq. 14; SPEC §8).
//!
//! The model is read from a URDF (the embedded `models/panda.urdf` by default).
//! Everything evaluated per control tick works on fixed-size nalgebra types
//! (`SVector<f64, 7>`, `SMatrix<f64, 6, 7>`, …) and never allocates.
//!
//! Conventions: SI units, base frame `panda_link0`, gravity `(0, 0, -9.81)` m/s²,
//! geometric Jacobian with the linear rows first and base-frame axes.

mod panda;

pub use panda::{ModelError, PandaModel};

use nalgebra::{Isometry3, SMatrix, SVector};
use serde::{Deserialize, Serialize};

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
