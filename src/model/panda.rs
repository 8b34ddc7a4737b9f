//! The Panda as a serial chain read from its URDF; RNEA and CRBA on fixed-size types.
//!
//! [`PandaModel`] owns the chain parameters read by `urdf.rs`; every evaluation
//! runs the allocation-free kernels of `dynamics.rs`. See the [module
//! documentation](super) for the equations and conventions.

use std::path::Path;

use nalgebra::{Cholesky, Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::dynamics;
use super::urdf::{self, ChainParams};
use super::{DOF, Frame, GRAVITY, Jacobian, JointLimits, JointVector, MassMatrix, ModelTerms};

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
    /// A link the model needs is not in the URDF.
    #[error("URDF {source_name} has no link {link} ({context})")]
    MissingLink {
        source_name: String,
        link: String,
        context: String,
    },
    /// One of `panda_joint1` … `panda_joint7` is not in the URDF.
    #[error(
        "URDF {source_name} has no joint {joint}; the arm must be the chain panda_joint1 … panda_joint7"
    )]
    MissingJoint { source_name: String, joint: String },
    /// A joint has a type the model cannot use there.
    #[error(
        "URDF {source_name}: joint {joint} is {found}; panda_joint1..7 must be revolute, other joints fixed (or prismatic fingers)"
    )]
    WrongJointType {
        source_name: String,
        joint: String,
        found: String,
    },
    /// The links and joints do not form the 7-revolute serial chain.
    #[error("URDF {source_name} is not a 7-revolute serial chain: {message}")]
    NotSerialChain {
        source_name: String,
        message: String,
    },
    /// A joint's origin, axis or limits are unusable.
    #[error("URDF {source_name}: joint {joint}: {message}")]
    BadJoint {
        source_name: String,
        joint: String,
        message: String,
    },
    /// A link's mass or inertia is non-finite or negative.
    #[error("URDF {source_name}: link {link}: {message}")]
    BadInertial {
        source_name: String,
        link: String,
        message: String,
    },
    /// The inertias make the mass matrix singular (e.g. massless links at the wrist).
    #[error(
        "URDF {source_name}: the mass matrix is not positive definite at q = {q:?}; every moving link (with what is fixed to it) needs mass and inertia"
    )]
    SingularMassMatrix { source_name: String, q: [f64; DOF] },
}

/// The Panda's kinematic and dynamic model.
///
/// Evaluation methods take `&self`, allocate nothing and never panic; non-finite
/// inputs give non-finite outputs (and [`PandaModel::forward_dynamics`] zeros).
#[derive(Debug, Clone)]
pub struct PandaModel {
    params: ChainParams,
    joint_names: [String; DOF],
}

impl PandaModel {
    /// The model of the embedded `models/panda.urdf`.
    pub fn embedded() -> Result<Self, ModelError> {
        Self::from_urdf_str(super::EMBEDDED_PANDA_URDF, "embedded models/panda.urdf")
    }
    /// Builds the model from URDF text; `source_name` names it in errors.
    pub fn from_urdf_str(urdf: &str, source_name: &str) -> Result<Self, ModelError> {
        let params = urdf::read_chain(urdf, source_name)?;
        let model = PandaModel {
            params,
            joint_names: urdf::JOINT_NAMES.map(str::to_owned),
        };
        // A valid chain has a positive-definite M everywhere; check two configurations
        // so that forward_dynamics' Cholesky cannot fail on a model that was accepted.
        for q in [JointVector::zeros(), urdf::mid_range(&model.params.limits)] {
            let m = model.mass_matrix(&q);
            if !m.iter().all(|x| x.is_finite()) || Cholesky::new(m).is_none() {
                return Err(ModelError::SingularMassMatrix {
                    source_name: source_name.to_owned(),
                    q: q.into(),
                });
            }
        }
        Ok(model)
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
        &self.params.limits
    }
    /// Names of the seven joints (`panda_joint1` …), in order.
    pub fn joint_names(&self) -> &[String; DOF] {
        &self.joint_names
    }
    /// Names of the chain links, base first (`panda_link0` … `panda_link7`).
    pub fn link_names(&self) -> &[String; DOF + 1] {
        &self.params.link_names
    }
    /// Total mass of the moving links, with everything lumped onto them (kg).
    pub fn moving_mass(&self) -> f64 {
        self.params.bodies.iter().map(|b| b.mass).sum()
    }
    /// Pose of `frame` in the base frame.
    pub fn pose(&self, q: &JointVector, frame: Frame) -> Isometry3<f64> {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let (r, p) = dynamics::frame_pose(&self.params, &kin, urdf::frame_index(frame));
        isometry(&r, &p)
    }
    /// Poses of the chain's link frames `panda_link0` … `panda_link7` in the base frame.
    pub fn link_poses(&self, q: &JointVector) -> [Isometry3<f64>; DOF + 1] {
        let kin = dynamics::forward_kinematics(&self.params, q);
        std::array::from_fn(|i| isometry(&kin.rot[i], &kin.pos[i]))
    }
    /// Geometric Jacobian of `frame` (linear rows first, base axes).
    pub fn jacobian(&self, q: &JointVector, frame: Frame) -> Jacobian {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let f = urdf::frame_index(frame);
        let (_, p) = dynamics::frame_pose(&self.params, &kin, f);
        dynamics::jacobian(&kin, self.params.frame_anchor[f], &p)
    }
    /// Mass matrix M(q) (CRBA).
    pub fn mass_matrix(&self, q: &JointVector) -> MassMatrix {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let bodies = dynamics::world_bodies(&self.params, &kin);
        dynamics::mass_matrix(&kin, &bodies)
    }
    /// Coriolis and centrifugal torques C(q, q̇) q̇.
    pub fn coriolis(&self, q: &JointVector, qd: &JointVector) -> JointVector {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let bodies = dynamics::world_bodies(&self.params, &kin);
        dynamics::rnea(&kin, &bodies, qd, &JointVector::zeros(), &Vector3::zeros())
    }
    /// Gravity torques G(q).
    pub fn gravity(&self, q: &JointVector) -> JointVector {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let bodies = dynamics::world_bodies(&self.params, &kin);
        dynamics::gravity(&kin, &bodies, &GRAVITY)
    }
    /// Inverse dynamics τ = M q̈ + C q̇ + G (RNEA).
    pub fn inverse_dynamics(
        &self,
        q: &JointVector,
        qd: &JointVector,
        qdd: &JointVector,
    ) -> JointVector {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let bodies = dynamics::world_bodies(&self.params, &kin);
        dynamics::rnea(&kin, &bodies, qd, qdd, &(-GRAVITY))
    }
    /// Forward dynamics q̈ = M⁻¹ (τ − C q̇ − G).
    ///
    /// Solved with the fixed-size (stack) Cholesky factorisation of M. M is
    /// positive definite for every model [`PandaModel::from_urdf_str`] accepts;
    /// should the factorisation still fail (non-finite `q`), the result is all
    /// zeros rather than a panic, so callers must reject non-finite states first.
    pub fn forward_dynamics(
        &self,
        q: &JointVector,
        qd: &JointVector,
        tau: &JointVector,
    ) -> JointVector {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let bodies = dynamics::world_bodies(&self.params, &kin);
        let m = dynamics::mass_matrix(&kin, &bodies);
        let bias = dynamics::rnea(&kin, &bodies, qd, &JointVector::zeros(), &(-GRAVITY));
        match Cholesky::new(m) {
            Some(chol) => chol.solve(&(tau - bias)),
            None => JointVector::zeros(),
        }
    }
    /// [`PandaModel::forward_dynamics`] under `tau + G(q)` (with `add_gravity`) `+ extra`
    /// (added in that order), with G from the same kinematics pass: the same numbers as
    /// `forward_dynamics(q, qd, &(tau + gravity(q) + extra))` for one forward kinematics
    /// instead of two (the simulated robot evaluates it four times a millisecond).
    pub fn forward_dynamics_with(
        &self,
        q: &JointVector,
        qd: &JointVector,
        tau: &JointVector,
        add_gravity: bool,
        extra: Option<&JointVector>,
    ) -> JointVector {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let bodies = dynamics::world_bodies(&self.params, &kin);
        let mut tau = *tau;
        if add_gravity {
            tau += dynamics::gravity(&kin, &bodies, &GRAVITY);
        }
        if let Some(e) = extra {
            tau += e;
        }
        let m = dynamics::mass_matrix(&kin, &bodies);
        let bias = dynamics::rnea(&kin, &bodies, qd, &JointVector::zeros(), &(-GRAVITY));
        match Cholesky::new(m) {
            Some(chol) => chol.solve(&(tau - bias)),
            None => JointVector::zeros(),
        }
    }
    /// All terms the control law needs, in one pass.
    pub fn terms(&self, q: &JointVector, qd: &JointVector, frame: Frame) -> ModelTerms {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let bodies = dynamics::world_bodies(&self.params, &kin);
        let f = urdf::frame_index(frame);
        let (r, p) = dynamics::frame_pose(&self.params, &kin, f);
        ModelTerms {
            pose: isometry(&r, &p),
            jacobian: dynamics::jacobian(&kin, self.params.frame_anchor[f], &p),
            mass: dynamics::mass_matrix(&kin, &bodies),
            coriolis: dynamics::rnea(&kin, &bodies, qd, &JointVector::zeros(), &Vector3::zeros()),
            gravity: dynamics::gravity(&kin, &bodies, &GRAVITY),
        }
    }
    /// Kinetic energy ½ q̇ᵀ M q̇ (J).
    ///
    /// Computed from the link velocities, `Σ ½ m |v_c|² + ½ ωᵀ I ω`, which equals
    /// `½ q̇ᵀ M q̇` (the tests check it).
    pub fn kinetic_energy(&self, q: &JointVector, qd: &JointVector) -> f64 {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let bodies = dynamics::world_bodies(&self.params, &kin);
        dynamics::kinetic_energy(&kin, &bodies, qd)
    }
    /// Potential energy of all links in gravity, relative to the base (J).
    ///
    /// `V = Σ m_i 9.81 z_ci` over the moving links (with their lumped loads);
    /// its gradient is G(q).
    pub fn potential_energy(&self, q: &JointVector) -> f64 {
        let kin = dynamics::forward_kinematics(&self.params, q);
        let bodies = dynamics::world_bodies(&self.params, &kin);
        dynamics::potential_energy(&bodies, &GRAVITY)
    }
}

fn isometry(r: &nalgebra::Matrix3<f64>, p: &Vector3<f64>) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Isometry3::from_parts(Translation3::from(*p), rotation)
}
