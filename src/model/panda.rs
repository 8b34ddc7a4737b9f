//! The Panda as a serial chain read from its URDF; RNEA and CRBA on fixed-size types.
//! (Implementation in progress.)

use std::path::Path;

use nalgebra::Isometry3;

use super::{Frame, Jacobian, JointLimits, JointVector, MassMatrix, ModelTerms};

/// Errors building the model from a URDF.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The URDF could not be read or parsed.
    #[error("cannot read URDF {source_name}: {message}")]
    Urdf {
        source_name: String,
        message: String,
    },
}

/// The Panda's kinematic and dynamic model.
#[derive(Debug, Clone)]
pub struct PandaModel {
    limits: JointLimits,
}

impl PandaModel {
    /// The model of the embedded `models/panda.urdf`.
    pub fn embedded() -> Result<Self, ModelError> {
        Self::from_urdf_str(super::EMBEDDED_PANDA_URDF, "embedded models/panda.urdf")
    }
    /// Builds the model from URDF text; `source_name` names it in errors.
    pub fn from_urdf_str(_urdf: &str, _source_name: &str) -> Result<Self, ModelError> {
        todo!()
    }
    /// Builds the model from a URDF file.
    pub fn from_urdf_file(path: &Path) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::Urdf {
            source_name: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_urdf_str(&text, &path.display().to_string())
    }
    /// Joint limits read from the URDF.
    pub fn limits(&self) -> &JointLimits {
        &self.limits
    }
    /// Pose of `frame` in the base frame.
    pub fn pose(&self, _q: &JointVector, _frame: Frame) -> Isometry3<f64> {
        todo!()
    }
    /// Geometric Jacobian of `frame` (linear rows first, base axes).
    pub fn jacobian(&self, _q: &JointVector, _frame: Frame) -> Jacobian {
        todo!()
    }
    /// Mass matrix M(q) (CRBA).
    pub fn mass_matrix(&self, _q: &JointVector) -> MassMatrix {
        todo!()
    }
    /// Coriolis and centrifugal torques C(q, q̇) q̇.
    pub fn coriolis(&self, _q: &JointVector, _qd: &JointVector) -> JointVector {
        todo!()
    }
    /// Gravity torques G(q).
    pub fn gravity(&self, _q: &JointVector) -> JointVector {
        todo!()
    }
    /// Inverse dynamics τ = M q̈ + C q̇ + G (RNEA).
    pub fn inverse_dynamics(
        &self,
        _q: &JointVector,
        _qd: &JointVector,
        _qdd: &JointVector,
    ) -> JointVector {
        todo!()
    }
    /// Forward dynamics q̈ = M⁻¹ (τ − C q̇ − G).
    pub fn forward_dynamics(
        &self,
        _q: &JointVector,
        _qd: &JointVector,
        _tau: &JointVector,
    ) -> JointVector {
        todo!()
    }
    /// All terms the control law needs, in one pass.
    pub fn terms(&self, _q: &JointVector, _qd: &JointVector, _frame: Frame) -> ModelTerms {
        todo!()
    }
    /// Kinetic energy ½ q̇ᵀ M q̇ (J).
    pub fn kinetic_energy(&self, _q: &JointVector, _qd: &JointVector) -> f64 {
        todo!()
    }
    /// Potential energy of all links in gravity, relative to the base (J).
    pub fn potential_energy(&self, _q: &JointVector) -> f64 {
        todo!()
    }
}
