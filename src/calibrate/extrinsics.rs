//! Eye-to-hand extrinsic calibration of a fixed camera (paper B §5.7; SPEC §2).
//!
//! A checkerboard is rigidly mounted on the flange (unknown `X = T_flange_board`); the
//! camera is fixed (unknown `Z = T_base_cam`, the config's `position` and `orientation`).
//! At arm pose `i` the flange pose `A_i = T_base_flange(q_i)` comes from the joint angles
//! (forward kinematics of the project's Panda model) and the camera sees the board's inner
//! corners `b_k` (board frame) at pixels `m_ik`.
//!
//! 1. **Initial value**: the single-view board pose `B_i = T_cam_board_i` of every image
//!    and the closed-form solution of `A_i X = Z B_i` ([`super::hand_eye`], Shah 2013).
//! 2. **Refinement**: Levenberg–Marquardt ([`super::least_squares::minimize`], MINPACK's
//!    trust-region LM) on the corner reprojection error over all images, with the
//!    intrinsics and distortion fixed from the config:
//!
//!    ```text
//!    E(Z, X) = Σ_i Σ_k ‖π(Z⁻¹ A_i X b_k) − m_ik‖²                        (px²)
//!    ```
//!
//!    `π` is the camera model of paper B eq. 29 with OpenCV distortion
//!    ([`CameraModel`]). Both rotations are parameterized by a rotation vector about the
//!    initial value, `R = R₀ exp([φ]ₓ)`; the analytic Jacobian uses
//!    `∂p_c/∂ω_Z = [p_c]ₓ`, `∂p_c/∂t_Z = −R_Zᵀ`, `∂p_c/∂ω_X = −R_Zᵀ R_A R_X [b]ₓ`,
//!    `∂p_c/∂t_X = R_Zᵀ R_A` (right perturbations, `p_c = R_Zᵀ(A_i X b − t_Z)`), times the
//!    right Jacobian of SO(3) `J_r(φ) = I − (1 − cos θ)/θ² [φ]ₓ + (θ − sin θ)/θ³ [φ]ₓ²`
//!    (Barfoot 2017, eq. 7.77a).
//! 3. **Uncertainty**: first order, `Σ = σ̂² (JᵀJ)⁻¹` at the minimum with
//!    `σ̂² = E / (2N − 12)` (Hartley & Zisserman 2004, §5.2). Rotation standard deviations
//!    are about the camera's own axes, position standard deviations along the base axes.
//!    They cover the corner noise only, not errors of the intrinsics or of the robot's
//!    kinematics.
//!
//! While the worst view's RMS error exceeds [`ExtrinsicsOptions::max_view_rms_px`] (an
//! image taken at another pose than its row says, a false detection), that view is dropped
//! and the rest refined again; the result lists the dropped views.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Point3, SMatrix, Translation3, UnitQuaternion, Vector2,
    Vector3,
};

use super::board::Checkerboard;
use super::hand_eye::{
    HandEyeError, HandEyeSolution, MIN_POSES, check_pose_diversity, solve_ax_zb,
};
use super::least_squares::{LeastSquaresOptions, LeastSquaresSolution, ResidualModel, minimize};
use crate::vision::camera::{CameraModel, CameraModelError};

/// One image of the board: where the arm was and what the camera saw.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardView {
    /// Name of the view in messages (the image file).
    pub label: String,
    /// `A_i = T_base_flange` from the joint angles.
    pub flange: Isometry3<f64>,
    /// The board pose in the camera from this image alone, `B_i = T_cam_board`.
    pub board_in_camera: Isometry3<f64>,
    /// Detected pixel of every board point, in the board's corner order.
    pub corners: Vec<Vector2<f64>>,
}

/// Options of [`calibrate_extrinsics`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtrinsicsOptions {
    /// The worst view is dropped while its RMS reprojection error (px) is larger.
    pub max_view_rms_px: f64,
    /// Evaluations of the LM solver at most, per parameter (the crate's `patience`).
    pub patience: usize,
}

impl Default for ExtrinsicsOptions {
    fn default() -> Self {
        ExtrinsicsOptions {
            max_view_rms_px: 3.0,
            patience: 200,
        }
    }
}

/// Why the extrinsics could not be calibrated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ExtrinsicsError {
    /// The closed-form solution failed (too few or degenerate poses).
    #[error(transparent)]
    HandEye(#[from] HandEyeError),
    /// A view has another number of corners than the board.
    #[error("view `{view}`: {got} corners, the board has {want}")]
    CornerCount {
        /// The view.
        view: String,
        /// Corners given.
        got: usize,
        /// Board points.
        want: usize,
    },
    /// The camera's intrinsics are unusable.
    #[error(transparent)]
    Camera(#[from] CameraModelError),
    /// The refinement put a board behind the camera or diverged.
    #[error(
        "camera `{camera}`: the reprojection refinement failed ({reason}); check that every \
         image row in the poses file belongs to its image and that the intrinsics are right"
    )]
    Refinement {
        /// Camera name.
        camera: String,
        /// What the solver said.
        reason: String,
    },
    /// Too many views were dropped as outliers.
    #[error(
        "camera `{camera}`: only {kept} of {total} views reproject within {max_px} px; the \
         joint angles of the others do not match their images (wrong row, arm still moving \
         when the image was taken?) or the intrinsics are wrong"
    )]
    TooManyOutliers {
        /// Camera name.
        camera: String,
        /// Views kept.
        kept: usize,
        /// Views given.
        total: usize,
        /// The threshold (px).
        max_px: f64,
    },
}

/// Reprojection error of one view at the solution.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewResidual {
    /// The view's label.
    pub label: String,
    /// RMS over its corners (px).
    pub rms_px: f64,
    /// Largest corner error (px).
    pub max_px: f64,
    /// Whether the view was dropped as an outlier (then not part of the solution).
    pub dropped: bool,
}

/// First-order standard deviations of the solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtrinsicsUncertainty {
    /// Camera position along the base x, y, z (m).
    pub camera_position_m: [f64; 3],
    /// Camera rotation about its own x, y, z axes (deg).
    pub camera_rotation_deg: [f64; 3],
    /// Board offset on the flange along the flange x, y, z (m).
    pub board_position_m: [f64; 3],
    /// Board rotation about its own axes (deg).
    pub board_rotation_deg: [f64; 3],
}

/// The calibrated camera pose and what it rests on.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtrinsicsCalibration {
    /// `Z = T_base_cam`: `translation` is the config's `position`, `rotation` its
    /// `orientation` (camera → base).
    pub base_camera: Isometry3<f64>,
    /// `X = T_flange_board`.
    pub flange_board: Isometry3<f64>,
    /// The closed-form initial value.
    pub initial: HandEyeSolution,
    /// RMS reprojection error of the initial value over the views used (px).
    pub initial_rms_px: f64,
    /// RMS reprojection error over all corners of the views used (px).
    pub rms_px: f64,
    /// Per view, in the order given.
    pub views: Vec<ViewResidual>,
    /// Views the solution uses.
    pub views_used: usize,
    /// Standard deviations.
    pub uncertainty: ExtrinsicsUncertainty,
    /// Residual evaluations of the LM solver (both passes).
    pub evaluations: usize,
}

/// The camera with its pose reset to the identity, so `project` works in the camera frame.
fn intrinsics_only(camera: &CameraModel) -> Result<CameraModel, CameraModelError> {
    CameraModel::new(
        &camera.name,
        camera.intrinsics,
        [0.0; 3],
        [0.0, 0.0, 0.0, 1.0],
        camera.fov_diagonal.to_degrees(),
    )
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Right Jacobian of SO(3) at the rotation vector `phi`.
fn right_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let k = skew(phi);
    if theta < 1e-6 {
        return Matrix3::identity() - k * 0.5 + k * k / 6.0;
    }
    let t2 = theta * theta;
    Matrix3::identity() - k * ((1.0 - theta.cos()) / t2)
        + k * k * ((theta - theta.sin()) / (t2 * theta))
}

/// The reprojection problem of step 2: `x = [φ_Z, t_Z, φ_X, t_X]` with the rotations
/// `R_Z = R_Z0 exp([φ_Z]ₓ)`, `R_X = R_X0 exp([φ_X]ₓ)`.
struct ReprojectionModel<'a> {
    camera: &'a CameraModel,
    board: &'a [Vector3<f64>],
    views: Vec<&'a BoardView>,
    /// `R_Z0`, `R_X0`: the rotations the rotation vectors are measured from.
    z_rotation0: UnitQuaternion<f64>,
    x_rotation0: UnitQuaternion<f64>,
}

fn rows3(x: &DVector<f64>, first: usize) -> Vector3<f64> {
    Vector3::new(x[first], x[first + 1], x[first + 2])
}

impl<'a> ReprojectionModel<'a> {
    /// The model centred on `(z, x)` and its parameter vector there (`φ = 0`).
    fn new(
        camera: &'a CameraModel,
        board: &'a [Vector3<f64>],
        views: Vec<&'a BoardView>,
        z: &Isometry3<f64>,
        x: &Isometry3<f64>,
    ) -> (Self, DVector<f64>) {
        let mut params = DVector::zeros(12);
        params.rows_mut(3, 3).copy_from(&z.translation.vector);
        params.rows_mut(9, 3).copy_from(&x.translation.vector);
        let model = ReprojectionModel {
            camera,
            board,
            views,
            z_rotation0: z.rotation,
            x_rotation0: x.rotation,
        };
        (model, params)
    }

    /// `Z = T_base_cam` at `x`.
    fn base_camera(&self, x: &DVector<f64>) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(rows3(x, 3)),
            self.z_rotation0 * UnitQuaternion::from_scaled_axis(rows3(x, 0)),
        )
    }

    /// `X = T_flange_board` at `x`.
    fn flange_board(&self, x: &DVector<f64>) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(rows3(x, 9)),
            self.x_rotation0 * UnitQuaternion::from_scaled_axis(rows3(x, 6)),
        )
    }

    /// Residual `π(p_c) − m` of every corner of `view` (px) at `x`, or `None` when a corner
    /// is behind the camera.
    fn view_residuals(&self, x: &DVector<f64>, view: &BoardView) -> Option<Vec<Vector2<f64>>> {
        let cam_board = self.base_camera(x).inverse() * view.flange * self.flange_board(x);
        self.board
            .iter()
            .zip(&view.corners)
            .map(|(b, m)| {
                let p = cam_board * Point3::from(*b);
                Some(self.camera.project(&p.coords)? - m)
            })
            .collect()
    }
}

impl ResidualModel for ReprojectionModel<'_> {
    fn name(&self) -> String {
        format!("eye-to-hand extrinsics of {}", self.camera.name)
    }

    fn parameter_count(&self) -> usize {
        12
    }

    fn residual_count(&self) -> usize {
        2 * self.board.len() * self.views.len()
    }

    fn residuals(&self, x: &DVector<f64>, out: &mut DVector<f64>) -> bool {
        let mut row = 0;
        for view in &self.views {
            let Some(errors) = self.view_residuals(x, view) else {
                return false;
            };
            for e in errors {
                out[row] = e.x;
                out[row + 1] = e.y;
                row += 2;
            }
        }
        true
    }

    fn jacobian(&self, x: &DVector<f64>, out: &mut DMatrix<f64>) -> bool {
        let z = self.base_camera(x);
        let xb = self.flange_board(x);
        let rz_t = z.rotation.to_rotation_matrix().into_inner().transpose();
        let rx = xb.rotation.to_rotation_matrix().into_inner();
        let jr_z = right_jacobian(&rows3(x, 0));
        let jr_x = right_jacobian(&rows3(x, 6));
        let mut row = 0;
        for view in &self.views {
            let ra = view.flange.rotation.to_rotation_matrix().into_inner();
            let cam_board = z.inverse() * view.flange * xb;
            let rz_t_ra = rz_t * ra;
            for b in self.board {
                let p_c = (cam_board * Point3::from(*b)).coords;
                // The camera model's pose is the identity: its Jacobian is ∂(u, v)/∂p_c.
                let Some((_, jp)) = self.camera.project_with_jacobian(&p_c) else {
                    return false;
                };
                let mut d = SMatrix::<f64, 3, 12>::zeros();
                d.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&(skew(&p_c) * jr_z));
                d.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rz_t));
                d.fixed_view_mut::<3, 3>(0, 6)
                    .copy_from(&(-(rz_t_ra * rx) * skew(b) * jr_x));
                d.fixed_view_mut::<3, 3>(0, 9).copy_from(&rz_t_ra);
                out.view_mut((row, 0), (2, 12)).copy_from(&(jp * d));
                row += 2;
            }
        }
        true
    }
}

fn rms(residuals: &[Vector2<f64>]) -> f64 {
    if residuals.is_empty() {
        return 0.0;
    }
    (residuals.iter().map(|e| e.norm_squared()).sum::<f64>() / residuals.len() as f64).sqrt()
}

/// A refined `(Z, X)` and the residual evaluations it took.
struct Refined {
    base_camera: Isometry3<f64>,
    flange_board: Isometry3<f64>,
    evaluations: usize,
}

/// Runs LM ([`minimize`]) on `views` from `(z, x)`.
fn refine(
    camera: &CameraModel,
    board: &[Vector3<f64>],
    views: Vec<&BoardView>,
    (z, x): (&Isometry3<f64>, &Isometry3<f64>),
    options: &ExtrinsicsOptions,
) -> Result<Refined, ExtrinsicsError> {
    let (model, start) = ReprojectionModel::new(camera, board, views, z, x);
    let lm = LeastSquaresOptions {
        patience: options.patience,
        ..LeastSquaresOptions::default()
    };
    let sol = minimize(&model, start, &lm).map_err(|e| ExtrinsicsError::Refinement {
        camera: camera.name.clone(),
        reason: e.to_string(),
    })?;
    if !sol.sum_of_squares().is_finite() {
        return Err(ExtrinsicsError::Refinement {
            camera: camera.name.clone(),
            reason: "the reprojection error is not finite".into(),
        });
    }
    Ok(Refined {
        base_camera: model.base_camera(&sol.params),
        flange_board: model.flange_board(&sol.params),
        evaluations: sol.evaluations,
    })
}

fn std_devs(cov: &DMatrix<f64>, first: usize, scale: f64) -> [f64; 3] {
    [0, 1, 2].map(|k| cov[(first + k, first + k)].max(0.0).sqrt() * scale)
}

/// `H`: the half turn of a checkerboard about its centre, mapping inner corner `k` onto
/// corner `N − 1 − k` (`H b_k = b_{N−1−k}`, `H² = I`).
pub fn board_half_turn(board: &Checkerboard) -> Isometry3<f64> {
    let s = board.square_m();
    Isometry3::from_parts(
        Translation3::new(
            f64::from(board.cols() - 1) * s,
            f64::from(board.rows() - 1) * s,
            0.0,
        ),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
    )
}

/// Relabels the views of a board that looks the same after a half turn, so every view
/// numbers its corners the same way on the physical board.
///
/// A detector cannot tell corner 0 of such a board from the last corner, so a view may
/// carry the corners in reverse order and a board pose `B_i' = B_i H` (with `H` the half
/// turn, `b_{N−1−k} = H b_k`, an involution). Conjugate rotations have equal angles:
/// `A_jᵀ A_i X = X B_jᵀ B_i` gives `∠(R_Ajᵀ R_Ai) = ∠(R_Bjᵀ R_Bi)`. Going through the views
/// in order, each one keeps or reverses its labels, whichever makes these angles agree
/// better with the views already settled. Returns which views were reversed.
pub fn resolve_half_turns(views: &mut [BoardView], half_turn: &Isometry3<f64>) -> Vec<bool> {
    let mut flipped = vec![false; views.len()];
    for i in 1..views.len() {
        let flipped_pose = views[i].board_in_camera * half_turn;
        let score = |b_i: &Isometry3<f64>| {
            views[..i]
                .iter()
                .map(|vj| {
                    let arm = (vj.flange.rotation.inverse() * views[i].flange.rotation).angle();
                    let seen = (vj.board_in_camera.rotation.inverse() * b_i.rotation).angle();
                    (arm - seen).abs()
                })
                .sum::<f64>()
        };
        if score(&flipped_pose) < score(&views[i].board_in_camera) {
            views[i].board_in_camera = flipped_pose;
            views[i].corners.reverse();
            flipped[i] = true;
        }
    }
    flipped
}

/// Calibrates `Z = T_base_cam` (and `X = T_flange_board`) from board views.
///
/// `camera` supplies the intrinsics and distortion (its pose is ignored); `board` holds the
/// board points in the board frame, in the order of every view's `corners`.
pub fn calibrate_extrinsics(
    camera: &CameraModel,
    board: &[Vector3<f64>],
    views: &[BoardView],
    options: &ExtrinsicsOptions,
) -> Result<ExtrinsicsCalibration, ExtrinsicsError> {
    for v in views {
        if v.corners.len() != board.len() {
            return Err(ExtrinsicsError::CornerCount {
                view: v.label.clone(),
                got: v.corners.len(),
                want: board.len(),
            });
        }
    }
    let intrinsics = intrinsics_only(camera)?;
    let flanges: Vec<_> = views.iter().map(|v| v.flange).collect();
    let measured: Vec<_> = views.iter().map(|v| v.board_in_camera).collect();
    let initial = solve_ax_zb(&flanges, &measured)?;

    // Residuals of a view at a pose pair, through a model centred there (φ = 0).
    let residuals_at = |z: &Isometry3<f64>, x: &Isometry3<f64>, v: &BoardView| {
        let (model, params) = ReprojectionModel::new(&intrinsics, board, Vec::new(), z, x);
        model
            .view_residuals(&params, v)
            .ok_or_else(|| ExtrinsicsError::Refinement {
                camera: camera.name.clone(),
                reason: format!("view `{}`: the board lies behind the camera", v.label),
            })
    };
    let mut initial_errors = Vec::new();
    for v in views {
        initial_errors.extend(residuals_at(
            &initial.base_camera,
            &initial.flange_board,
            v,
        )?);
    }
    let mut solution = refine(
        &intrinsics,
        board,
        views.iter().collect(),
        (&initial.base_camera, &initial.flange_board),
        options,
    )?;
    let mut evaluations = solution.evaluations;

    // Drop the worst view while it does not fit, refining again each time.
    let mut dropped = vec![false; views.len()];
    loop {
        let mut worst: Option<(usize, f64)> = None;
        for (i, v) in views.iter().enumerate() {
            if dropped[i] {
                continue;
            }
            let r = rms(&residuals_at(
                &solution.base_camera,
                &solution.flange_board,
                v,
            )?);
            if r > options.max_view_rms_px && worst.is_none_or(|(_, w)| r > w) {
                worst = Some((i, r));
            }
        }
        let Some((i, _)) = worst else { break };
        dropped[i] = true;
        let kept_views: Vec<&BoardView> = views
            .iter()
            .zip(&dropped)
            .filter(|(_, d)| !**d)
            .map(|(v, _)| v)
            .collect();
        if kept_views.len() < MIN_POSES {
            return Err(ExtrinsicsError::TooManyOutliers {
                camera: camera.name.clone(),
                kept: kept_views.len(),
                total: views.len(),
                max_px: options.max_view_rms_px,
            });
        }
        let kept_flanges: Vec<_> = kept_views.iter().map(|v| v.flange).collect();
        check_pose_diversity(&kept_flanges)?;
        let start = (solution.base_camera, solution.flange_board);
        solution = refine(
            &intrinsics,
            board,
            kept_views,
            (&start.0, &start.1),
            options,
        )?;
        evaluations += solution.evaluations;
    }
    let (z, x) = (solution.base_camera, solution.flange_board);
    let kept_views: Vec<&BoardView> = views
        .iter()
        .zip(&dropped)
        .filter(|(_, d)| !**d)
        .map(|(v, _)| v)
        .collect();
    let kept = kept_views.len();

    let mut view_residuals = Vec::with_capacity(views.len());
    let mut used_errors = Vec::new();
    let mut initial_used = Vec::new();
    let per_view = board.len();
    for (i, (v, &d)) in views.iter().zip(&dropped).enumerate() {
        let e = residuals_at(&z, &x, v)?;
        view_residuals.push(ViewResidual {
            label: v.label.clone(),
            rms_px: rms(&e),
            max_px: e.iter().map(|r| r.norm()).fold(0.0, f64::max),
            dropped: d,
        });
        if !d {
            used_errors.extend(e);
            initial_used.extend_from_slice(&initial_errors[i * per_view..(i + 1) * per_view]);
        }
    }

    // First-order covariance at the minimum, with the model centred there (φ = 0, so the
    // rotation parameters are right perturbations of the solution).
    let (model, params) = ReprojectionModel::new(&intrinsics, board, kept_views, &z, &x);
    let m = model.residual_count();
    let mut residuals = DVector::zeros(m);
    let mut jacobian = DMatrix::zeros(m, 12);
    let singular = || ExtrinsicsError::Refinement {
        camera: camera.name.clone(),
        reason: "the normal equations are singular at the solution".into(),
    };
    if !(model.residuals(&params, &mut residuals) && model.jacobian(&params, &mut jacobian)) {
        return Err(singular());
    }
    let at_minimum = LeastSquaresSolution {
        params,
        residuals,
        jacobian,
        evaluations,
        converged: true,
        termination: String::new(),
    };
    let cov = at_minimum.covariance().ok_or_else(singular)?;
    let deg = 1f64.to_degrees();
    Ok(ExtrinsicsCalibration {
        base_camera: z,
        flange_board: x,
        initial,
        initial_rms_px: rms(&initial_used),
        rms_px: rms(&used_errors),
        views: view_residuals,
        views_used: kept,
        uncertainty: ExtrinsicsUncertainty {
            camera_position_m: std_devs(&cov, 3, 1.0),
            camera_rotation_deg: std_devs(&cov, 0, deg),
            board_position_m: std_devs(&cov, 9, 1.0),
            board_rotation_deg: std_devs(&cov, 6, deg),
        },
        evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::config::embedded_sim_vision;
    use rand::SeedableRng;
    use rand::rngs::SmallRng;
    use rand_distr::{Distribution, Normal};

    /// Paper B's board: 8 × 6 inner corners of 24.5 mm.
    fn board() -> Vec<Vector3<f64>> {
        Checkerboard::default().corners_3d()
    }

    fn sim_camera(i: usize) -> CameraModel {
        let config = embedded_sim_vision();
        CameraModel::from_config(&config.cameras[i]).expect("camera")
    }

    fn true_mount() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(-0.085, -0.06, 0.012),
            UnitQuaternion::from_euler_angles(0.02, -0.03, 0.4),
        )
    }

    /// Views of the board from the planned poses for sim camera `i`, with pixel noise and
    /// a noisy initial board pose (the single-view estimate is not exact).
    fn views(i: usize, n: usize, pixel_std: f64, seed: u64) -> (CameraModel, Vec<BoardView>) {
        use super::super::pose_plan::{BoardGeometry, PosePlanOptions, plan_calibration_poses};
        use crate::model::{Frame, PandaModel};
        let camera = sim_camera(i);
        let model = PandaModel::embedded().expect("model");
        let b = board();
        let geometry = BoardGeometry::of_checkerboard(&Checkerboard::default());
        let x = true_mount();
        let poses = plan_calibration_poses(
            &model,
            &camera,
            &geometry,
            &x,
            n,
            seed,
            &PosePlanOptions::default(),
        )
        .expect("poses");
        let z = Isometry3::from_parts(Translation3::from(camera.position), camera.rotation);
        let mut rng = SmallRng::seed_from_u64(seed);
        let noise = Normal::new(0.0, pixel_std.max(1e-300)).expect("std");
        let pose_noise = Normal::new(0.0, 0.003).expect("std");
        let views = poses
            .iter()
            .enumerate()
            .map(|(k, q)| {
                let flange = model.pose(q, Frame::Flange);
                let board_in_camera = z.inverse() * flange * x;
                let corners = b
                    .iter()
                    .map(|p| {
                        let uv = camera
                            .project(&(flange * x * Point3::from(*p)).coords)
                            .expect("in view");
                        if pixel_std > 0.0 {
                            uv + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng))
                        } else {
                            uv
                        }
                    })
                    .collect();
                let perturb = Isometry3::from_parts(
                    Translation3::from(Vector3::from_fn(|_, _| pose_noise.sample(&mut rng))),
                    UnitQuaternion::from_scaled_axis(Vector3::from_fn(|_, _| {
                        pose_noise.sample(&mut rng)
                    })),
                );
                BoardView {
                    label: format!("view{k}.png"),
                    flange,
                    board_in_camera: board_in_camera * perturb,
                    corners,
                }
            })
            .collect();
        (camera, views)
    }

    fn pose_error(c: &ExtrinsicsCalibration, camera: &CameraModel) -> (f64, f64) {
        (
            (c.base_camera.translation.vector - camera.position).norm(),
            c.base_camera
                .rotation
                .angle_to(&camera.rotation)
                .to_degrees(),
        )
    }

    #[test]
    fn right_jacobian_matches_finite_differences() {
        let phi = Vector3::new(0.3, -0.7, 0.2);
        let jr = right_jacobian(&phi);
        let r0 = UnitQuaternion::from_scaled_axis(phi);
        let h = 1e-7;
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = h;
            let r1 = UnitQuaternion::from_scaled_axis(phi + d);
            let local = (r0.inverse() * r1).scaled_axis() / h;
            assert!(
                (local - jr.column(k)).norm() < 1e-6,
                "{local} vs {}",
                jr.column(k)
            );
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        use super::super::least_squares::central_difference_jacobian;
        let (camera, views) = views(0, 4, 0.0, 3);
        let intrinsics = intrinsics_only(&camera).expect("camera");
        let b = board();
        let z = Isometry3::from_parts(Translation3::from(camera.position), camera.rotation);
        let (model, mut x0) =
            ReprojectionModel::new(&intrinsics, &b, views.iter().collect(), &z, &true_mount());
        // Away from φ = 0, so the right Jacobian matters.
        x0[0] = 0.05;
        x0[7] = -0.04;
        let m = model.residual_count();
        let mut analytic = DMatrix::zeros(m, 12);
        let mut numeric = DMatrix::zeros(m, 12);
        assert!(model.jacobian(&x0, &mut analytic));
        assert!(central_difference_jacobian(&model, &x0, &mut numeric));
        for k in 0..12 {
            let err = (numeric.column(k) - analytic.column(k)).amax();
            assert!(
                err < 1e-4 * analytic.column(k).amax().max(1.0),
                "param {k}: {err}"
            );
        }
    }

    #[test]
    fn exact_corners_give_the_exact_camera_pose() {
        for cam in [0, 1] {
            let (camera, views) = views(cam, 10, 0.0, 5);
            let c = calibrate_extrinsics(&camera, &board(), &views, &ExtrinsicsOptions::default())
                .expect("calibrates");
            let (dt, dr) = pose_error(&c, &camera);
            assert!(dt < 1e-6 && dr < 1e-5, "camera {cam}: {dt} m, {dr}°");
            assert!(c.rms_px < 1e-5, "{}", c.rms_px);
            assert!(
                c.initial_rms_px > 0.1,
                "the initial value was perturbed: {}",
                c.initial_rms_px
            );
            let x = true_mount();
            assert!((c.flange_board.translation.vector - x.translation.vector).norm() < 1e-6);
            assert_eq!(c.views_used, 10);
        }
    }

    #[test]
    fn noisy_corners_give_the_pose_within_tolerance_and_an_honest_uncertainty() {
        let (camera, views) = views(0, 12, 0.3, 6);
        let c = calibrate_extrinsics(&camera, &board(), &views, &ExtrinsicsOptions::default())
            .expect("calibrates");
        let (dt, dr) = pose_error(&c, &camera);
        assert!(dt < 0.002 && dr < 0.2, "{dt} m, {dr}°");
        // The RMS of 2-D noise of 0.3 px per axis is about 0.3·√2.
        assert!((c.rms_px - 0.3 * 2f64.sqrt()).abs() < 0.08, "{}", c.rms_px);
        // The error is within a few standard deviations of the estimate.
        let u = c.uncertainty;
        let std_pos = u
            .camera_position_m
            .iter()
            .map(|s| s * s)
            .sum::<f64>()
            .sqrt();
        assert!(std_pos > 1e-6 && dt < 5.0 * std_pos, "{dt} vs σ {std_pos}");
        let std_rot = u
            .camera_rotation_deg
            .iter()
            .map(|s| s * s)
            .sum::<f64>()
            .sqrt();
        assert!(std_rot > 1e-5 && dr < 5.0 * std_rot, "{dr} vs σ {std_rot}");
    }

    #[test]
    fn a_view_with_wrong_joint_angles_is_dropped() {
        let (camera, mut views) = views(1, 10, 0.2, 8);
        // View 3's image was taken at another pose than its row says.
        views[3].flange *= Isometry3::from_parts(
            Translation3::new(0.02, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.1, 0.0),
        );
        let c = calibrate_extrinsics(&camera, &board(), &views, &ExtrinsicsOptions::default())
            .expect("calibrates");
        assert!(c.views[3].dropped, "{:?}", c.views[3]);
        assert_eq!(c.views_used, 9);
        assert!(c.views.iter().filter(|v| v.dropped).count() == 1);
        let (dt, dr) = pose_error(&c, &camera);
        assert!(dt < 0.002 && dr < 0.2, "{dt} m, {dr}°");
    }

    #[test]
    fn reversed_corner_labels_of_a_symmetric_board_are_undone() {
        let (camera, views) = views(0, 10, 0.1, 11);
        // 8 × 6 corners of 24.5 mm: corner N−1−k = H corner k.
        let half_turn = board_half_turn(&Checkerboard::default());
        let b = board();
        for k in 0..b.len() {
            assert!(
                (half_turn * Point3::from(b[k]))
                    .coords
                    .metric_distance(&b[47 - k])
                    < 1e-12
            );
        }
        let mut mixed = views.clone();
        for i in [2, 3, 7] {
            mixed[i].corners.reverse();
            mixed[i].board_in_camera *= half_turn;
        }
        // Without relabelling the calibration is wrong or refused.
        let wrong = calibrate_extrinsics(&camera, &b, &mixed, &ExtrinsicsOptions::default());
        assert!(
            wrong.map_or(true, |c| c.views_used < 10),
            "mixed labels went unnoticed"
        );
        let flipped = resolve_half_turns(&mut mixed, &half_turn);
        let expected: Vec<bool> = (0..10).map(|i| [2, 3, 7].contains(&i)).collect();
        assert_eq!(flipped, expected);
        let c = calibrate_extrinsics(&camera, &b, &mixed, &ExtrinsicsOptions::default())
            .expect("calibrates");
        let (dt, dr) = pose_error(&c, &camera);
        assert!(
            dt < 0.001 && dr < 0.1 && c.views_used == 10,
            "{dt} m, {dr}°"
        );
    }

    #[test]
    fn degenerate_and_malformed_views_are_refused() {
        let (camera, views) = views(0, 6, 0.0, 9);
        let e = calibrate_extrinsics(
            &camera,
            &board(),
            &views[..2],
            &ExtrinsicsOptions::default(),
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                ExtrinsicsError::HandEye(HandEyeError::TooFewPoses { got: 2, .. })
            ),
            "{e}"
        );
        let mut short = views.clone();
        short[1].corners.pop();
        let e = calibrate_extrinsics(&camera, &board(), &short, &ExtrinsicsOptions::default())
            .unwrap_err();
        assert!(
            matches!(e, ExtrinsicsError::CornerCount { got: 47, .. }),
            "{e}"
        );
        // All flange orientations alike: rotate every view's flange to the first's.
        let mut same = views.clone();
        for v in &mut same {
            v.flange.rotation = views[0].flange.rotation;
        }
        let e = calibrate_extrinsics(&camera, &board(), &same, &ExtrinsicsOptions::default())
            .unwrap_err();
        assert!(
            matches!(e, ExtrinsicsError::HandEye(HandEyeError::NoRotation { .. })),
            "{e}"
        );
    }
}
