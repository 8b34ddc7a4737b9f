//! Nonlinear least squares for calibration-sized problems (dozens to a few hundred
//! parameters), by Levenberg–Marquardt, and the pose parametrization the calibrations share.
//!
//! Minimizes `F(x) = ½ Σ r_i(x)²`. Each step solves the damped normal equations
//! `(JᵀJ + λ D²) δ = −Jᵀr` (Moré 1978, "The Levenberg–Marquardt algorithm: implementation
//! and theory", the MINPACK `lmder` trust-region form with QR of `J`). The solver is the
//! `levenberg-marquardt` crate (rust-cv, a port of MINPACK), which builds on nalgebra 0.34
//! like the rest of graspd; this module adapts it to a small [`ResidualModel`] trait with
//! dynamic sizes, a central-difference Jacobian by default, and the first-order
//! covariance of the solution:
//!
//! ```text
//! σ̂² = Σ r_i² / (m − n),      Cov(x̂) = σ̂² (JᵀJ)⁻¹
//! ```
//!
//! (`m` residuals, `n` parameters; Hartley & Zisserman 2004, §5.2.) Poses are 6-vectors
//! `[ω, t]`: the rotation vector `ω` (axis × angle, Rodrigues) and the translation.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::storage::Owned;
use nalgebra::{DMatrix, DVector, Dyn, Isometry3, Translation3, UnitQuaternion, Vector3};

/// Why a least-squares problem was not solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LeastSquaresError {
    /// Fewer residuals than parameters: the problem is under-determined.
    #[error(
        "least squares `{problem}`: {residuals} residuals for {parameters} parameters; need at least as many residuals"
    )]
    UnderDetermined {
        /// Name of the problem.
        problem: String,
        /// Residuals.
        residuals: usize,
        /// Parameters.
        parameters: usize,
    },
    /// The residuals are not defined at the start point.
    #[error(
        "least squares `{problem}`: the residuals are not defined at the initial guess (NaN, or a point behind the camera)"
    )]
    BadStart {
        /// Name of the problem.
        problem: String,
    },
    /// The solver stopped on a numerical failure.
    #[error("least squares `{problem}`: the solver failed ({reason})")]
    Failed {
        /// Name of the problem.
        problem: String,
        /// The solver's termination reason.
        reason: String,
    },
}

/// A least-squares problem: residuals `r(x)` and optionally their Jacobian.
pub trait ResidualModel {
    /// Name used in errors (e.g. `intrinsics of top`).
    fn name(&self) -> String;
    /// Number of parameters `n`.
    fn parameter_count(&self) -> usize;
    /// Number of residuals `m`.
    fn residual_count(&self) -> usize;
    /// Writes `r(x)` into `out` (length `m`); `false` where the model is undefined.
    fn residuals(&self, x: &DVector<f64>, out: &mut DVector<f64>) -> bool;
    /// Writes `∂r/∂x` into `out` (`m × n`); the default is [`central_difference_jacobian`].
    fn jacobian(&self, x: &DVector<f64>, out: &mut DMatrix<f64>) -> bool {
        central_difference_jacobian(self, x, out)
    }
}

/// Step of the central difference for parameter value `v`.
pub fn difference_step(v: f64) -> f64 {
    1e-6 * v.abs().max(1e-2)
}

/// `∂r/∂x` by central differences, `(r(x + h e_k) − r(x − h e_k)) / 2h`.
pub fn central_difference_jacobian<M: ResidualModel + ?Sized>(
    model: &M,
    x: &DVector<f64>,
    out: &mut DMatrix<f64>,
) -> bool {
    let m = model.residual_count();
    let mut xp = x.clone();
    let mut rp = DVector::zeros(m);
    let mut rm = DVector::zeros(m);
    for k in 0..x.len() {
        let h = difference_step(x[k]);
        xp[k] = x[k] + h;
        let ok_p = model.residuals(&xp, &mut rp);
        xp[k] = x[k] - h;
        let ok_m = model.residuals(&xp, &mut rm);
        xp[k] = x[k];
        if !(ok_p && ok_m) {
            return false;
        }
        out.set_column(k, &((&rp - &rm) / (2.0 * h)));
    }
    true
}

/// Options of [`minimize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeastSquaresOptions {
    /// Relative tolerance on the cost and the step (MINPACK `ftol`, `xtol`).
    pub tolerance: f64,
    /// At most `patience · (n + 1)` residual evaluations.
    pub patience: usize,
}

impl Default for LeastSquaresOptions {
    fn default() -> Self {
        LeastSquaresOptions {
            tolerance: 1e-12,
            patience: 100,
        }
    }
}

/// The minimum found.
#[derive(Debug, Clone, PartialEq)]
pub struct LeastSquaresSolution {
    /// Parameters at the minimum.
    pub params: DVector<f64>,
    /// Residuals there.
    pub residuals: DVector<f64>,
    /// Jacobian there.
    pub jacobian: DMatrix<f64>,
    /// Residual evaluations used.
    pub evaluations: usize,
    /// Whether a convergence test was met (otherwise the evaluation budget ran out).
    pub converged: bool,
    /// The solver's termination reason, for reports.
    pub termination: String,
}

impl LeastSquaresSolution {
    /// `Σ r_i²`.
    pub fn sum_of_squares(&self) -> f64 {
        self.residuals.norm_squared()
    }

    /// First-order covariance `σ̂² (JᵀJ)⁻¹`; `None` when `JᵀJ` is singular or `m ≤ n`.
    pub fn covariance(&self) -> Option<DMatrix<f64>> {
        let (m, n) = self.jacobian.shape();
        if m <= n {
            return None;
        }
        let sigma2 = self.sum_of_squares() / (m - n) as f64;
        let jtj = self.jacobian.transpose() * &self.jacobian;
        let inv = jtj.cholesky()?.inverse();
        Some(inv * sigma2)
    }

    /// Standard deviations of the parameters (square roots of the covariance diagonal).
    pub fn standard_deviations(&self) -> Option<DVector<f64>> {
        let c = self.covariance()?;
        Some(c.diagonal().map(|v| v.max(0.0).sqrt()))
    }
}

/// The adapter from [`ResidualModel`] to the crate's problem trait.
struct Problem<'a, M: ?Sized> {
    model: &'a M,
    x: DVector<f64>,
}

impl<M: ResidualModel + ?Sized> LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_, M> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let mut r = DVector::zeros(self.model.residual_count());
        self.model.residuals(&self.x, &mut r).then_some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let mut j = DMatrix::zeros(self.model.residual_count(), self.model.parameter_count());
        self.model.jacobian(&self.x, &mut j).then_some(j)
    }
}

/// Minimizes `½‖r(x)‖²` from `initial`.
pub fn minimize<M: ResidualModel + ?Sized>(
    model: &M,
    initial: DVector<f64>,
    options: &LeastSquaresOptions,
) -> Result<LeastSquaresSolution, LeastSquaresError> {
    let (m, n) = (model.residual_count(), model.parameter_count());
    if m < n || n == 0 || initial.len() != n {
        return Err(LeastSquaresError::UnderDetermined {
            problem: model.name(),
            residuals: m,
            parameters: n.max(initial.len()),
        });
    }
    let problem = Problem { model, x: initial };
    if problem
        .residuals()
        .is_none_or(|r| !r.iter().all(|v| v.is_finite()))
    {
        return Err(LeastSquaresError::BadStart {
            problem: model.name(),
        });
    }
    let tol = options.tolerance.max(f64::EPSILON);
    let (problem, report) = LevenbergMarquardt::new()
        .with_ftol(tol)
        .with_xtol(tol)
        .with_gtol(0.0)
        .with_patience(options.patience.max(1))
        .minimize(problem);
    let converged = report.termination.was_successful();
    let usable = converged || matches!(report.termination, TerminationReason::LostPatience);
    let fail = |reason: String| LeastSquaresError::Failed {
        problem: model.name(),
        reason,
    };
    if !usable {
        return Err(fail(format!("{:?}", report.termination)));
    }
    let residuals = problem
        .residuals()
        .ok_or_else(|| fail("residuals undefined at the solution".into()))?;
    let jacobian = problem
        .jacobian()
        .ok_or_else(|| fail("Jacobian undefined at the solution".into()))?;
    Ok(LeastSquaresSolution {
        params: problem.x,
        residuals,
        jacobian,
        evaluations: report.number_of_evaluations,
        converged,
        termination: format!("{:?}", report.termination),
    })
}

/// `[ω, t]` (rotation vector, translation) of a pose.
pub fn pose_to_params(pose: &Isometry3<f64>) -> [f64; 6] {
    let w = pose.rotation.scaled_axis();
    let t = pose.translation.vector;
    [w.x, w.y, w.z, t.x, t.y, t.z]
}

/// The pose of `[ω, t]`; `p` must hold at least 6 values (more are ignored).
pub fn pose_from_params(p: &[f64]) -> Isometry3<f64> {
    let (w, t) = match p {
        [a, b, c, d, e, f, ..] => (Vector3::new(*a, *b, *c), Vector3::new(*d, *e, *f)),
        _ => (Vector3::zeros(), Vector3::zeros()),
    };
    Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(w))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as least squares: r = (10 (y − x²), 1 − x).
    struct Rosenbrock;

    impl ResidualModel for Rosenbrock {
        fn name(&self) -> String {
            "rosenbrock".into()
        }
        fn parameter_count(&self) -> usize {
            2
        }
        fn residual_count(&self) -> usize {
            2
        }
        fn residuals(&self, x: &DVector<f64>, out: &mut DVector<f64>) -> bool {
            out[0] = 10.0 * (x[1] - x[0] * x[0]);
            out[1] = 1.0 - x[0];
            true
        }
    }

    #[test]
    fn minimizes_rosenbrock_from_the_classic_start() {
        let s = minimize(
            &Rosenbrock,
            DVector::from_vec(vec![-1.2, 1.0]),
            &LeastSquaresOptions::default(),
        )
        .expect("solves");
        assert!(s.converged, "{}", s.termination);
        assert!(
            (s.params[0] - 1.0).abs() < 1e-9 && (s.params[1] - 1.0).abs() < 1e-9,
            "{}",
            s.params
        );
    }

    /// y = a·exp(b·t) + c sampled with known noise-free values, and an analytic Jacobian.
    struct ExpFit {
        t: Vec<f64>,
        y: Vec<f64>,
    }

    impl ResidualModel for ExpFit {
        fn name(&self) -> String {
            "exp fit".into()
        }
        fn parameter_count(&self) -> usize {
            3
        }
        fn residual_count(&self) -> usize {
            self.t.len()
        }
        fn residuals(&self, x: &DVector<f64>, out: &mut DVector<f64>) -> bool {
            for (i, (t, y)) in self.t.iter().zip(&self.y).enumerate() {
                out[i] = x[0] * (x[1] * t).exp() + x[2] - y;
            }
            true
        }
        fn jacobian(&self, x: &DVector<f64>, out: &mut DMatrix<f64>) -> bool {
            for (i, t) in self.t.iter().enumerate() {
                let e = (x[1] * t).exp();
                out[(i, 0)] = e;
                out[(i, 1)] = x[0] * t * e;
                out[(i, 2)] = 1.0;
            }
            true
        }
    }

    #[test]
    fn fits_a_known_curve_and_its_covariance_shrinks_with_less_noise() {
        let t: Vec<f64> = (0..40).map(|i| i as f64 * 0.1).collect();
        let truth = [2.0, -0.7, 0.5];
        // Deterministic "noise": a fixed alternating pattern.
        let fit = |amp: f64| {
            let y = t
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    truth[0] * (truth[1] * t).exp()
                        + truth[2]
                        + amp * if i % 2 == 0 { 1.0 } else { -1.0 }
                })
                .collect();
            let model = ExpFit { t: t.clone(), y };
            minimize(
                &model,
                DVector::from_vec(vec![1.0, -0.1, 0.0]),
                &LeastSquaresOptions::default(),
            )
            .expect("solves")
        };
        let exact = fit(0.0);
        for (k, v) in truth.iter().enumerate() {
            assert!((exact.params[k] - v).abs() < 1e-8, "{}", exact.params);
        }
        let noisy = fit(0.01);
        let loud = fit(0.1);
        let (s1, s2) = (
            noisy.standard_deviations().expect("regular"),
            loud.standard_deviations().expect("regular"),
        );
        assert!(s1[0] > 0.0 && s2[0] > 5.0 * s1[0], "{s1} {s2}");
    }

    #[test]
    fn numeric_jacobian_matches_the_analytic_one() {
        let t: Vec<f64> = (0..10).map(|i| i as f64 * 0.3).collect();
        let model = ExpFit {
            y: vec![0.0; t.len()],
            t,
        };
        let x = DVector::from_vec(vec![1.5, -0.4, 0.2]);
        let (mut a, mut b) = (DMatrix::zeros(10, 3), DMatrix::zeros(10, 3));
        assert!(model.jacobian(&x, &mut a));
        assert!(central_difference_jacobian(&model, &x, &mut b));
        assert!((a - b).abs().max() < 1e-7);
    }

    #[test]
    fn refuses_under_determined_problems_and_bad_starts() {
        let model = ExpFit {
            t: vec![0.0, 1.0],
            y: vec![0.0, 1.0],
        };
        let e = minimize(&model, DVector::zeros(3), &LeastSquaresOptions::default()).unwrap_err();
        assert!(
            matches!(e, LeastSquaresError::UnderDetermined { .. }),
            "{e}"
        );
        let model = ExpFit {
            t: vec![0.0, 1.0, 2.0, 3.0],
            y: vec![f64::NAN; 4],
        };
        let e = minimize(&model, DVector::zeros(3), &LeastSquaresOptions::default()).unwrap_err();
        assert!(matches!(e, LeastSquaresError::BadStart { .. }), "{e}");
    }

    #[test]
    fn pose_parameters_round_trip() {
        let pose = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.7),
            UnitQuaternion::from_euler_angles(0.3, -1.1, 2.4),
        );
        let back = pose_from_params(&pose_to_params(&pose));
        assert!((back.to_homogeneous() - pose.to_homogeneous()).norm() < 1e-12);
    }
}
