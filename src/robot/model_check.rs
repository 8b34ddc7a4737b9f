//! Start-up comparison of the robot's own dynamic model with ours.
//!
//! The impedance law (paper A eq. 15) uses our `M(q)`, `C(q,q̇)q̇` and `J(q)`, while the
//! robot cancels gravity with its own `G(q)` (paper A eq. 14). If the two models disagree —
//! a wrong URDF, an end-effector mass set in Desk but not in our URDF, a different arm —
//! the controller's behaviour differs from the simulation it was tuned in. At connect
//! the Franka driver evaluates both at the current `(q, q̇)` and reports every term whose
//! largest absolute element difference
//! `e = max_ij |A_ours,ij − A_robot,ij|` exceeds its tolerance:
//! mass matrix in kg·m², gravity and Coriolis torques in Nm, the flange Jacobian in m/rad
//! (linear rows) and rad/rad (angular rows).
//!
//! This module is pure (no robot needed) so it is tested in every build.

use crate::model::{Frame, Jacobian, JointVector, MassMatrix, PandaModel};

/// The model terms at one state, from one model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSnapshot {
    /// Joint-space inertia matrix `M(q)` (kg·m²).
    pub mass: MassMatrix,
    /// Coriolis and centrifugal torques `C(q,q̇)q̇` (Nm).
    pub coriolis: JointVector,
    /// Gravity torques `G(q)` (Nm).
    pub gravity: JointVector,
    /// Geometric Jacobian of the flange, linear rows first, base-frame axes.
    pub jacobian: Jacobian,
}

impl ModelSnapshot {
    /// Our model's terms at `(q, q̇)`, flange Jacobian.
    pub fn of(model: &PandaModel, q: &JointVector, dq: &JointVector) -> Self {
        ModelSnapshot {
            mass: model.mass_matrix(q),
            coriolis: model.coriolis(q, dq),
            gravity: model.gravity(q),
            jacobian: model.jacobian(q, Frame::Flange),
        }
    }
}

/// Tolerances of the comparison (see the module docs for units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelTolerances {
    /// Mass-matrix entries (kg·m²).
    pub mass: f64,
    /// Gravity and Coriolis torques (Nm).
    pub torque: f64,
    /// Jacobian entries.
    pub jacobian: f64,
}

/// One term over its tolerance.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelDisagreement {
    /// `mass`, `coriolis`, `gravity` or `jacobian`.
    pub term: &'static str,
    /// Largest absolute element difference (NaN when either side is not finite).
    pub max_abs_diff: f64,
    /// Row of that element (joint index for vectors, 0-based).
    pub row: usize,
    /// Column of that element (0 for vectors).
    pub col: usize,
    /// The tolerance it exceeds.
    pub tolerance: f64,
}

impl std::fmt::Display for ModelDisagreement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} differs by {:.4} at ({}, {}) (tolerance {})",
            self.term, self.max_abs_diff, self.row, self.col, self.tolerance
        )
    }
}

/// Largest |a − b| over all elements and where; NaN (and that element) when any element
/// of either side is not finite.
fn max_diff<const R: usize, const C: usize>(
    a: &nalgebra::SMatrix<f64, R, C>,
    b: &nalgebra::SMatrix<f64, R, C>,
) -> (f64, usize, usize) {
    let mut best = (0.0, 0, 0);
    for c in 0..C {
        for r in 0..R {
            let d = (a[(r, c)] - b[(r, c)]).abs();
            if !d.is_finite() {
                return (f64::NAN, r, c);
            }
            if d > best.0 {
                best = (d, r, c);
            }
        }
    }
    best
}

/// Every term of `ours` that differs from `robot` by more than its tolerance
/// (a non-finite difference always counts). Empty when the models agree.
pub fn compare(
    ours: &ModelSnapshot,
    robot: &ModelSnapshot,
    tol: &ModelTolerances,
) -> Vec<ModelDisagreement> {
    let terms = [
        ("mass", max_diff(&ours.mass, &robot.mass), tol.mass),
        (
            "coriolis",
            max_diff(&ours.coriolis, &robot.coriolis),
            tol.torque,
        ),
        (
            "gravity",
            max_diff(&ours.gravity, &robot.gravity),
            tol.torque,
        ),
        (
            "jacobian",
            max_diff(&ours.jacobian, &robot.jacobian),
            tol.jacobian,
        ),
    ];
    terms
        .into_iter()
        .filter(|(_, (d, _, _), t)| d.is_nan() || d > t)
        .map(|(term, (d, row, col), tolerance)| ModelDisagreement {
            term,
            max_abs_diff: d,
            row,
            col,
            tolerance,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PANDA_READY_Q;

    fn tol() -> ModelTolerances {
        ModelTolerances {
            mass: 0.05,
            torque: 0.5,
            jacobian: 0.005,
        }
    }

    fn snapshot() -> ModelSnapshot {
        let model = PandaModel::embedded().expect("embedded model");
        let q = JointVector::from(PANDA_READY_Q);
        let dq = JointVector::from([0.1, -0.2, 0.3, 0.1, -0.1, 0.2, 0.0]);
        ModelSnapshot::of(&model, &q, &dq)
    }

    #[test]
    fn identical_models_agree() {
        let s = snapshot();
        assert!(compare(&s, &s.clone(), &tol()).is_empty());
    }

    #[test]
    fn a_heavier_end_effector_shows_in_gravity_only() {
        let ours = snapshot();
        let mut robot = ours.clone();
        robot.gravity[1] += 3.0;
        let d = compare(&ours, &robot, &tol());
        assert_eq!(d.len(), 1, "{d:?}");
        assert_eq!(d[0].term, "gravity");
        assert_eq!(d[0].row, 1);
        assert!((d[0].max_abs_diff - 3.0).abs() < 1e-9);
    }

    #[test]
    fn small_differences_are_tolerated_and_large_ones_reported() {
        let ours = snapshot();
        let mut robot = ours.clone();
        robot.mass[(2, 3)] += 0.01;
        robot.jacobian[(0, 4)] -= 0.02;
        let d = compare(&ours, &robot, &tol());
        assert_eq!(d.len(), 1, "{d:?}");
        assert_eq!((d[0].term, d[0].row, d[0].col), ("jacobian", 0, 4));
        assert!(d[0].to_string().contains("jacobian differs by 0.0200"));
    }

    #[test]
    fn non_finite_robot_terms_are_reported() {
        let ours = snapshot();
        let mut robot = ours.clone();
        robot.coriolis[6] = f64::NAN;
        let d = compare(&ours, &robot, &tol());
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].term, "coriolis");
        assert!(d[0].max_abs_diff.is_nan());
        assert_eq!(d[0].row, 6);
    }
}
