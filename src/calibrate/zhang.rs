//! Intrinsic calibration from views of a planar target (Zhang 2000, "A flexible new
//! technique for camera calibration", IEEE TPAMI 22(11):1330–1334), and the pose of a
//! planar target seen by a calibrated camera.
//!
//! Camera model: [`CameraModel`]'s pinhole with OpenCV radial-tangential distortion
//! (paper B eq. 29), zero skew. Notation of the paper: `A = [[α, γ, u0], [0, β, v0],
//! [0, 0, 1]]` (here `fx, 0, cx / fy, cy`), a plane point `M = (X, Y, 0)`.
//!
//! 1. **Homographies** (eq. 2): `s·m̃ = H·M̃`, `H = [h1 h2 h3] = λ·A·[r1 r2 t]`, one per
//!    view by the normalized DLT of [`super::homography`].
//! 2. **Closed form for `A`** (§3.1): with `B = A⁻ᵀA⁻¹` (eq. 5) and
//!    `b = [B11, B12, B22, B13, B23, B33]ᵀ` (eq. 6), `hiᵀ B hj = v_ijᵀ b` with
//!    `v_ij = [hi1hj1, hi1hj2 + hi2hj1, hi2hj2, hi3hj1 + hi1hj3, hi3hj2 + hi2hj3, hi3hj3]ᵀ`
//!    (eq. 7). Each view gives `v12ᵀ b = 0` and `(v11 − v22)ᵀ b = 0` (eq. 8); zero skew
//!    adds `[0, 1, 0, 0, 0, 0]·b = 0` (§3.1). `V b = 0` (eq. 9) is solved by SVD; then
//!    (Appendix B, `γ = 0`):
//!    `v0 = (B12B13 − B11B23)/(B11B22 − B12²)`,
//!    `λ = B33 − (B13² + v0(B12B13 − B11B23))/B11`, `α = √(λ/B11)`,
//!    `β = √(λB11/(B11B22 − B12²))`, `u0 = −B13α²/λ`.
//!    Pixels are first moved to the image centre and scaled by `2/max(w, h)`
//!    (`H' = N·H`, `A = N⁻¹·A'`) so `V` is well conditioned.
//! 3. **Extrinsics** (§3.1): `r1 = κA⁻¹h1`, `r2 = κA⁻¹h2`, `r3 = r1 × r2`, `t = κA⁻¹h3`,
//!    `κ = 1/‖A⁻¹h1‖`, sign chosen so the target is in front (`t_z > 0`); `R` is made a
//!    rotation by the SVD projection of Appendix C.
//! 4. **Radial distortion guess** (§3.3, eq. 13): with the ideal pixels `(u, v)` and the
//!    observed `(ŭ, v̆)`, `[(u−u0)r², (u−u0)r⁴; (v−v0)r², (v−v0)r⁴]·[k1, k2]ᵀ = [ŭ−u, v̆−v]ᵀ`
//!    stacked over all points, solved in the least-squares sense; `p1 = p2 = k3 = 0`.
//! 5. **Maximum-likelihood refinement** (eqs. 10 and 14, extended to the 5-coefficient
//!    OpenCV model): Levenberg–Marquardt ([`super::least_squares`]) over
//!    `fx, fy, cx, cy, k1, k2, p1, p2 (, k3)` and 6 pose parameters per view, minimizing
//!    `Σ_i Σ_j ‖m_ij − m̂(A, k, R_i, t_i, M_j)‖²` (px²).
//!
//! Reported: the RMS reprojection error `√(Σ‖m − m̂‖² / N)` over all `N` points (px, as
//! OpenCV's `calibrateCamera` returns), per view, and the standard deviations of the
//! intrinsics from `σ̂²(JᵀJ)⁻¹` at the solution.
//!
//! [`planar_pose`] / [`board_pose`]: the pose of a planar target in a calibrated camera:
//! undistort the image points, homography to normalized coordinates (`A = I`), step 3, then
//! Levenberg–Marquardt over the 6 pose parameters on the pixel reprojection error.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector6,
};

use super::board::Checkerboard;
use super::homography::{HomographyError, homography};
use super::least_squares::{
    LeastSquaresError, LeastSquaresOptions, ResidualModel, difference_step, minimize,
    pose_from_params, pose_to_params,
};
pub use crate::vision::camera::Intrinsics;
use crate::vision::camera::{CameraModel, CameraModelError};

/// Why a calibration or a pose could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// Too few views for Zhang's method.
    #[error(
        "calibration: {views} usable views; need at least {minimum} views of the board at different tilts"
    )]
    TooFewViews {
        /// Views given.
        views: usize,
        /// Minimum.
        minimum: usize,
    },
    /// A view's point lists are unusable.
    #[error("calibration: view {view}: {source}")]
    View {
        /// Index of the view.
        view: usize,
        /// What is wrong with its points.
        #[source]
        source: HomographyError,
    },
    /// The closed form has no real solution: the views do not constrain the intrinsics.
    #[error(
        "calibration: the closed-form intrinsics are not defined ({what}); the views are \
         degenerate — tilt the board differently (not all parallel to each other or to the image)"
    )]
    Degenerate {
        /// Which quantity failed.
        what: &'static str,
    },
    /// The refinement failed.
    #[error("calibration: {0}")]
    Refine(#[from] LeastSquaresError),
    /// The camera model could not be built from the estimate.
    #[error("calibration: {0}")]
    Model(#[from] CameraModelError),
    /// The image size is zero.
    #[error("calibration: image size {width}x{height} is not usable")]
    ImageSize {
        /// Width (px).
        width: u32,
        /// Height (px).
        height: u32,
    },
}

/// One view of a planar target: plane points (m, target frame `z = 0`) and their pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarView {
    /// `(X, Y)` of each point on the target plane (m).
    pub plane: Vec<Vector2<f64>>,
    /// The pixel where each is seen (continuous convention).
    pub image: Vec<Vector2<f64>>,
}

/// Options of [`calibrate`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CalibrationOptions {
    /// Keep `k3 = 0` instead of estimating it.
    pub fix_k3: bool,
    /// The refinement's solver options.
    pub solver: LeastSquaresOptions,
}

/// Standard deviations (1σ, first order) of the estimated intrinsics; 0 for fixed ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntrinsicsStd {
    /// fx (px).
    pub fx: f64,
    /// fy (px).
    pub fy: f64,
    /// cx (px).
    pub cx: f64,
    /// cy (px).
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
}

/// The result of [`calibrate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The refined intrinsics.
    pub intrinsics: Intrinsics,
    /// Their standard deviations; `None` when `JᵀJ` is singular.
    pub std: Option<IntrinsicsStd>,
    /// The closed-form start (with the radial guess), for reports.
    pub initial: Intrinsics,
    /// RMS reprojection error over all points (px).
    pub rms_px: f64,
    /// RMS reprojection error of each view (px).
    pub view_rms_px: Vec<f64>,
    /// Pose of the target in each view: target frame → camera frame.
    pub target_to_camera: Vec<Isometry3<f64>>,
    /// Residual evaluations of the refinement.
    pub evaluations: usize,
    /// Whether the refinement met its convergence test.
    pub converged: bool,
}

/// A pose of a planar target in a calibrated camera.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarPose {
    /// Target frame → camera frame.
    pub target_to_camera: Isometry3<f64>,
    /// RMS reprojection error (px).
    pub rms_px: f64,
    /// Standard deviations of `[ω, t]` (rad, m); `None` when not determined.
    pub std: Option<[f64; 6]>,
}

/// The smallest number of views [`calibrate`] accepts.
pub const MIN_VIEWS: usize = 3;

/// `v_ij` of Zhang's eq. 7 for columns `i`, `j` of `H`.
fn v_ij(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let (hi, hj) = (h.column(i), h.column(j));
    [
        hi[0] * hj[0],
        hi[0] * hj[1] + hi[1] * hj[0],
        hi[1] * hj[1],
        hi[2] * hj[0] + hi[0] * hj[2],
        hi[2] * hj[1] + hi[1] * hj[2],
        hi[2] * hj[2],
    ]
}

/// Zhang's closed form (§3.1, Appendix B) with zero skew: `(fx, fy, cx, cy)` from the
/// homographies of at least 2 views (3 or more for a stable answer) of a `width × height`
/// image.
pub fn closed_form_intrinsics(
    homographies: &[Matrix3<f64>],
    width: u32,
    height: u32,
) -> Result<[f64; 4], CalibrationError> {
    if homographies.len() < 2 {
        return Err(CalibrationError::TooFewViews {
            views: homographies.len(),
            minimum: 2,
        });
    }
    let (w, h) = (f64::from(width), f64::from(height));
    let s = 2.0 / w.max(h);
    let n = Matrix3::new(s, 0.0, -s * w / 2.0, 0.0, s, -s * h / 2.0, 0.0, 0.0, 1.0);
    let rows = 2 * homographies.len() + 1;
    let mut v = DMatrix::<f64>::zeros(rows.max(6), 6);
    for (k, hm) in homographies.iter().enumerate() {
        let hn = n * hm;
        let hn = hn / hn.norm();
        let v12 = v_ij(&hn, 0, 1);
        let v11 = v_ij(&hn, 0, 0);
        let v22 = v_ij(&hn, 1, 1);
        for c in 0..6 {
            v[(2 * k, c)] = v12[c];
            v[(2 * k + 1, c)] = v11[c] - v22[c];
        }
    }
    // Zero skew: B12 = 0 (γ = 0), weighted like one view's rows.
    v[(rows - 1, 1)] = 1.0;
    let svd = v.svd(false, true);
    let v_t = svd
        .v_t
        .ok_or(CalibrationError::Degenerate { what: "SVD of V" })?;
    let imin = (0..svd.singular_values.len())
        .min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))
        .ok_or(CalibrationError::Degenerate { what: "SVD of V" })?;
    let mut b: Vec<f64> = v_t.row(imin).iter().copied().collect();
    if b[0] < 0.0 {
        for x in &mut b {
            *x = -*x;
        }
    }
    let (b11, b12, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4], b[5]);
    let den = b11 * b22 - b12 * b12;
    if !(den > 0.0 && b11 > 0.0) {
        return Err(CalibrationError::Degenerate {
            what: "B is not positive definite",
        });
    }
    let v0 = (b12 * b13 - b11 * b23) / den;
    let lambda = b33 - (b13 * b13 + v0 * (b12 * b13 - b11 * b23)) / b11;
    if lambda / b11 <= 0.0 || (lambda / b11).is_nan() {
        return Err(CalibrationError::Degenerate {
            what: "λ/B11 is not positive",
        });
    }
    let alpha = (lambda / b11).sqrt();
    let beta = (lambda * b11 / den).sqrt();
    let u0 = -b13 * alpha * alpha / lambda;
    let out = [alpha / s, beta / s, u0 / s + w / 2.0, v0 / s + h / 2.0];
    if out.iter().all(|x| x.is_finite()) && out[0] > 0.0 && out[1] > 0.0 {
        Ok(out)
    } else {
        Err(CalibrationError::Degenerate {
            what: "focal length",
        })
    }
}

/// The target pose (target → camera) from `H = λ·A·[r1 r2 t]` (Zhang §3.1, Appendix C);
/// `None` when `A⁻¹h1` vanishes.
pub fn pose_from_homography(a: &Matrix3<f64>, h: &Matrix3<f64>) -> Option<Isometry3<f64>> {
    let ainv = a.try_inverse()?;
    let (h1, h2, h3) = (h.column(0), h.column(1), h.column(2));
    let a1 = ainv * h1;
    let n1 = a1.norm();
    if !(n1.is_finite() && n1 > 0.0) {
        return None;
    }
    let mut kappa = 1.0 / n1;
    let t = ainv * h3 * kappa;
    if t.z < 0.0 {
        kappa = -kappa;
    }
    let r1 = ainv * h1 * kappa;
    let r2 = ainv * h2 * kappa;
    let t = ainv * h3 * kappa;
    let r3 = r1.cross(&r2);
    let q = Matrix3::from_columns(&[r1, r2, r3]);
    // Nearest rotation (Frobenius norm): U Vᵀ of the SVD (Appendix C).
    let svd = q.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Some(Isometry3::from_parts(Translation3::from(t), rot))
}

/// Residual of a point behind the camera: large, so the solver backs off.
const BEHIND_PX: f64 = 1e4;

/// Reprojection residuals of a set of views under intrinsics `params[..ni]` and per-view
/// poses.
struct ReprojectionModel<'a> {
    views: &'a [PlanarView],
    template: CameraModel,
    /// Number of intrinsic parameters in the vector (0: intrinsics fixed).
    intrinsic_count: usize,
    /// Start of each view's residuals.
    offsets: Vec<usize>,
    residual_count: usize,
    name: String,
}

impl<'a> ReprojectionModel<'a> {
    fn new(
        views: &'a [PlanarView],
        template: CameraModel,
        intrinsic_count: usize,
        name: String,
    ) -> Self {
        let mut offsets = Vec::with_capacity(views.len());
        let mut m = 0;
        for v in views {
            offsets.push(m);
            m += 2 * v.plane.len();
        }
        ReprojectionModel {
            views,
            template,
            intrinsic_count,
            offsets,
            residual_count: m,
            name,
        }
    }

    /// The camera with the intrinsics of `x` (or the template's when fixed).
    fn camera(&self, x: &DVector<f64>) -> CameraModel {
        let mut c = self.template.clone();
        if self.intrinsic_count >= 8 {
            let k = &mut c.intrinsics;
            k.fx = x[0];
            k.fy = x[1];
            k.cx = x[2];
            k.cy = x[3];
            k.distortion = [
                x[4],
                x[5],
                x[6],
                x[7],
                if self.intrinsic_count >= 9 { x[8] } else { 0.0 },
            ];
        }
        c
    }

    fn view_residuals(&self, cam: &CameraModel, x: &DVector<f64>, view: usize, out: &mut [f64]) {
        let p0 = self.intrinsic_count + 6 * view;
        let pose = pose_from_params(&x.as_slice()[p0..p0 + 6]);
        let v = &self.views[view];
        for (k, (m, obs)) in v.plane.iter().zip(&v.image).enumerate() {
            let pc = pose * nalgebra::Point3::new(m.x, m.y, 0.0);
            let (rx, ry) = match cam.project_camera(&pc.coords) {
                Some(px) if px.x.is_finite() && px.y.is_finite() => (px.x - obs.x, px.y - obs.y),
                _ => (BEHIND_PX, BEHIND_PX),
            };
            out[2 * k] = rx;
            out[2 * k + 1] = ry;
        }
    }
}

impl ResidualModel for ReprojectionModel<'_> {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn parameter_count(&self) -> usize {
        self.intrinsic_count + 6 * self.views.len()
    }

    fn residual_count(&self) -> usize {
        self.residual_count
    }

    fn residuals(&self, x: &DVector<f64>, out: &mut DVector<f64>) -> bool {
        if !x.iter().all(|v| v.is_finite()) {
            return false;
        }
        let cam = self.camera(x);
        let out = out.as_mut_slice();
        for view in 0..self.views.len() {
            let (a, n) = (self.offsets[view], 2 * self.views[view].plane.len());
            self.view_residuals(&cam, x, view, &mut out[a..a + n]);
        }
        true
    }

    /// Central differences that use the structure: a view's pose moves only its own
    /// residuals.
    fn jacobian(&self, x: &DVector<f64>, out: &mut DMatrix<f64>) -> bool {
        out.fill(0.0);
        let m = self.residual_count;
        let mut xp = x.clone();
        let (mut rp, mut rm) = (DVector::zeros(m), DVector::zeros(m));
        for k in 0..self.intrinsic_count {
            let h = difference_step(x[k]);
            xp[k] = x[k] + h;
            self.residuals(&xp, &mut rp);
            xp[k] = x[k] - h;
            self.residuals(&xp, &mut rm);
            xp[k] = x[k];
            out.set_column(k, &((&rp - &rm) / (2.0 * h)));
        }
        let cam = self.camera(x);
        for view in 0..self.views.len() {
            let (a, n) = (self.offsets[view], 2 * self.views[view].plane.len());
            let (mut bp, mut bm) = (vec![0.0; n], vec![0.0; n]);
            for p in 0..6 {
                let k = self.intrinsic_count + 6 * view + p;
                let h = difference_step(x[k]).max(1e-8);
                xp[k] = x[k] + h;
                self.view_residuals(&cam, &xp, view, &mut bp);
                xp[k] = x[k] - h;
                self.view_residuals(&cam, &xp, view, &mut bm);
                xp[k] = x[k];
                for r in 0..n {
                    out[(a + r, k)] = (bp[r] - bm[r]) / (2.0 * h);
                }
            }
        }
        true
    }
}

/// RMS of point distances in a residual vector `[dx0, dy0, dx1, dy1, …]`.
fn rms_of(r: &[f64]) -> f64 {
    let n = r.len() / 2;
    if n == 0 {
        return 0.0;
    }
    (r.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt()
}

/// Zhang's calibration from at least [`MIN_VIEWS`] views of a planar target in a
/// `width × height` image (see the module docs).
pub fn calibrate(
    views: &[PlanarView],
    width: u32,
    height: u32,
    options: &CalibrationOptions,
) -> Result<Calibration, CalibrationError> {
    if width == 0 || height == 0 {
        return Err(CalibrationError::ImageSize { width, height });
    }
    if views.len() < MIN_VIEWS {
        return Err(CalibrationError::TooFewViews {
            views: views.len(),
            minimum: MIN_VIEWS,
        });
    }
    let hs = views
        .iter()
        .enumerate()
        .map(|(i, v)| {
            homography(&v.plane, &v.image)
                .map_err(|source| CalibrationError::View { view: i, source })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let [fx, fy, cx, cy] = closed_form_intrinsics(&hs, width, height)?;
    let mut initial = Intrinsics {
        width,
        height,
        fx,
        fy,
        cx,
        cy,
        distortion: [0.0; 5],
    };
    let a = initial.matrix();
    let poses = hs
        .iter()
        .map(|h| {
            pose_from_homography(&a, h).ok_or(CalibrationError::Degenerate { what: "view pose" })
        })
        .collect::<Result<Vec<_>, _>>()?;

    // Radial guess, eq. 13.
    let mut dtd = nalgebra::Matrix2::<f64>::zeros();
    let mut dtd_rhs = Vector2::<f64>::zeros();
    for (v, pose) in views.iter().zip(&poses) {
        for (m, obs) in v.plane.iter().zip(&v.image) {
            let p = pose * nalgebra::Point3::new(m.x, m.y, 0.0);
            if p.z <= 0.0 {
                continue;
            }
            let (x, y) = (p.x / p.z, p.y / p.z);
            let r2 = x * x + y * y;
            let (u, vv) = (fx * x + cx, fy * y + cy);
            for (d, res) in [(u - cx, obs.x - u), (vv - cy, obs.y - vv)] {
                let row = Vector2::new(d * r2, d * r2 * r2);
                dtd += row * row.transpose();
                dtd_rhs += row * res;
            }
        }
    }
    if let Some(k) = dtd.try_inverse().map(|inv| inv * dtd_rhs)
        && k.iter().all(|v| v.is_finite() && v.abs() < 10.0)
    {
        initial.distortion[0] = k[0];
        initial.distortion[1] = k[1];
    }

    let ni = if options.fix_k3 { 8 } else { 9 };
    let template = initial.camera_model("calibration")?;
    let model = ReprojectionModel::new(views, template, ni, "intrinsics (Zhang)".into());
    let mut x0 = Vec::with_capacity(ni + 6 * views.len());
    x0.extend_from_slice(&[fx, fy, cx, cy]);
    x0.extend_from_slice(&initial.distortion[..ni - 4]);
    for p in &poses {
        x0.extend_from_slice(&pose_to_params(p));
    }
    let sol = minimize(&model, DVector::from_vec(x0), &options.solver)?;
    let x = &sol.params;
    let mut intrinsics = Intrinsics {
        width,
        height,
        fx: x[0],
        fy: x[1],
        cx: x[2],
        cy: x[3],
        distortion: [x[4], x[5], x[6], x[7], 0.0],
    };
    if ni == 9 {
        intrinsics.distortion[4] = x[8];
    }
    let std = sol.standard_deviations().map(|s| IntrinsicsStd {
        fx: s[0],
        fy: s[1],
        cx: s[2],
        cy: s[3],
        distortion: [s[4], s[5], s[6], s[7], if ni == 9 { s[8] } else { 0.0 }],
    });
    let r = sol.residuals.as_slice();
    let view_rms_px = (0..views.len())
        .map(|i| {
            let (a, n) = (model.offsets[i], 2 * views[i].plane.len());
            rms_of(&r[a..a + n])
        })
        .collect();
    let target_to_camera = (0..views.len())
        .map(|i| pose_from_params(&x.as_slice()[ni + 6 * i..ni + 6 * i + 6]))
        .collect();
    Ok(Calibration {
        intrinsics,
        std,
        initial,
        rms_px: rms_of(r),
        view_rms_px,
        target_to_camera,
        evaluations: sol.evaluations,
        converged: sol.converged,
    })
}

/// The pose of a planar target seen by a calibrated camera (see the module docs).
pub fn planar_pose(
    intrinsics: &Intrinsics,
    plane: &[Vector2<f64>],
    image: &[Vector2<f64>],
) -> Result<PlanarPose, CalibrationError> {
    let cam = intrinsics.camera_model("pose")?;
    let normalized = image
        .iter()
        .map(|p| cam.undistort(p))
        .collect::<Result<Vec<_>, _>>()?;
    let h = homography(plane, &normalized)
        .map_err(|source| CalibrationError::View { view: 0, source })?;
    let start = pose_from_homography(&Matrix3::identity(), &h)
        .ok_or(CalibrationError::Degenerate { what: "view pose" })?;
    let view = [PlanarView {
        plane: plane.to_vec(),
        image: image.to_vec(),
    }];
    let model = ReprojectionModel::new(&view, cam, 0, "target pose".into());
    let sol = minimize(
        &model,
        DVector::from_row_slice(&pose_to_params(&start)),
        &LeastSquaresOptions::default(),
    )?;
    let std = sol.standard_deviations().map(|s| {
        let v = Vector6::from_iterator(s.iter().copied());
        [v[0], v[1], v[2], v[3], v[4], v[5]]
    });
    Ok(PlanarPose {
        target_to_camera: pose_from_params(sol.params.as_slice()),
        rms_px: rms_of(sol.residuals.as_slice()),
        std,
    })
}

/// The pose of `board` (board frame → camera frame) from its inner corners `corners`
/// (corner order, continuous pixels) seen by a camera with `intrinsics`.
pub fn board_pose(
    intrinsics: &Intrinsics,
    board: &Checkerboard,
    corners: &[Vector2<f64>],
) -> Result<PlanarPose, CalibrationError> {
    if corners.len() != board.corner_count() {
        return Err(CalibrationError::View {
            view: 0,
            source: HomographyError::TooFewPoints {
                plane: board.corner_count(),
                image: corners.len(),
            },
        });
    }
    planar_pose(intrinsics, &board.corners_xy(), corners)
}

/// Largest difference (px) at `pixels` between the distortion displacement fields of
/// `estimate` and `reference`. At pixel `m`, with `n` = the reference's undistorted
/// normalized point of `m`, the displacement is `δ(n) = distort(n) − n`; the difference
/// `A_ref·(δ_est(n) − δ_ref(n))` (px, the reference's focal lengths) compares the two
/// lens polynomials at the same ray. Distortion coefficients trade off against each other,
/// so comparing fields is more telling than comparing coefficients.
pub fn distortion_field_difference_px(
    estimate: &Intrinsics,
    reference: &Intrinsics,
    pixels: &[Vector2<f64>],
) -> Result<f64, CameraModelError> {
    let (ce, cr) = (
        estimate.camera_model("estimate")?,
        reference.camera_model("reference")?,
    );
    let mut worst = 0.0f64;
    for m in pixels {
        let n = cr.undistort(m)?;
        let d = ce.distort(&n) - cr.distort(&n);
        worst = worst.max(Vector2::new(reference.fx * d.x, reference.fy * d.y).norm());
    }
    Ok(worst)
}

/// Pixels on a grid over `[inset, width − inset] × [inset, height − inset]`, `step` px apart.
pub fn image_grid(width: u32, height: u32, step_px: f64, inset_px: f64) -> Vec<Vector2<f64>> {
    let step = step_px.max(1.0);
    let (w, h) = (f64::from(width) - inset_px, f64::from(height) - inset_px);
    let mut out = Vec::new();
    let mut v = inset_px;
    while v <= h + 1e-9 {
        let mut u = inset_px;
        while u <= w + 1e-9 {
            out.push(Vector2::new(u, v));
            u += step;
        }
        v += step;
    }
    out
}

/// Rotation angle (rad) between two rotations.
pub fn rotation_angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn truth() -> Intrinsics {
        Intrinsics {
            width: 640,
            height: 480,
            fx: 495.0,
            fy: 497.5,
            cx: 322.3,
            cy: 236.8,
            distortion: [0.08, -0.15, 0.0008, -0.0005, 0.02],
        }
    }

    /// Target poses (target → camera) tilted about different axes.
    fn poses() -> Vec<Isometry3<f64>> {
        let facing = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        [
            (0.0, 0.0, 0.0, Vector3::new(-0.09, 0.06, 0.55)),
            (0.5, 0.1, 0.2, Vector3::new(-0.12, 0.1, 0.5)),
            (-0.4, 0.3, -0.5, Vector3::new(-0.05, 0.02, 0.6)),
            (0.2, -0.6, 1.0, Vector3::new(-0.1, 0.05, 0.45)),
            (-0.3, -0.3, 2.0, Vector3::new(0.02, 0.1, 0.7)),
            (0.6, 0.4, -2.5, Vector3::new(-0.15, 0.0, 0.65)),
        ]
        .iter()
        .map(|&(a, b, c, t)| {
            Isometry3::from_parts(
                Translation3::from(t),
                UnitQuaternion::from_euler_angles(a, b, c) * facing,
            )
        })
        .collect()
    }

    fn views(intr: &Intrinsics, noise: f64) -> Vec<PlanarView> {
        let cam = intr.camera_model("t").expect("valid");
        let board = Checkerboard::default();
        poses()
            .iter()
            .enumerate()
            .map(|(i, pose)| {
                let image = board
                    .corners_3d()
                    .iter()
                    .enumerate()
                    .map(|(k, p)| {
                        let px = cam
                            .project(&(pose * nalgebra::Point3::from(*p)).coords)
                            .expect("front");
                        // Deterministic pseudo-noise.
                        let a = ((i * 131 + k * 17) % 97) as f64 / 97.0 - 0.5;
                        let b = ((i * 71 + k * 29) % 89) as f64 / 89.0 - 0.5;
                        px + Vector2::new(a, b) * noise
                    })
                    .collect();
                PlanarView {
                    plane: board.corners_xy(),
                    image,
                }
            })
            .collect()
    }

    #[test]
    fn closed_form_is_exact_on_exact_pinhole_projections() {
        let mut t = truth();
        t.distortion = [0.0; 5];
        let vs = views(&t, 0.0);
        let hs: Vec<_> = vs
            .iter()
            .map(|v| homography(&v.plane, &v.image).expect("h"))
            .collect();
        let [fx, fy, cx, cy] = closed_form_intrinsics(&hs, 640, 480).expect("closed form");
        for (got, want) in [(fx, t.fx), (fy, t.fy), (cx, t.cx), (cy, t.cy)] {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        for (h, pose) in hs.iter().zip(poses()) {
            let p = pose_from_homography(&t.matrix(), h).expect("pose");
            assert!((p.translation.vector - pose.translation.vector).norm() < 1e-9);
            assert!(p.rotation.angle_to(&pose.rotation) < 1e-9);
        }
    }

    #[test]
    fn refinement_recovers_intrinsics_and_distortion() {
        let t = truth();
        let c = calibrate(&views(&t, 0.0), 640, 480, &CalibrationOptions::default())
            .expect("calibrates");
        let e = c.intrinsics;
        assert!(c.rms_px < 1e-6, "rms {}", c.rms_px);
        for (got, want) in [(e.fx, t.fx), (e.fy, t.fy), (e.cx, t.cx), (e.cy, t.cy)] {
            assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        }
        for k in 0..5 {
            assert!(
                (e.distortion[k] - t.distortion[k]).abs() < 1e-5,
                "{:?}",
                e.distortion
            );
        }
        // With noise: errors within a few standard deviations, and a sensible RMS.
        let c = calibrate(&views(&t, 0.3), 640, 480, &CalibrationOptions::default())
            .expect("calibrates");
        let std = c.std.expect("determined");
        assert!(c.rms_px > 0.05 && c.rms_px < 0.2, "rms {}", c.rms_px);
        for (got, want, s) in [
            (c.intrinsics.fx, t.fx, std.fx),
            (c.intrinsics.cx, t.cx, std.cx),
        ] {
            assert!(
                s > 0.0 && (got - want).abs() < 6.0 * s + 1e-3,
                "{got} vs {want} ± {s}"
            );
        }
        // Where the views saw the board, the two lenses bend rays alike.
        let seen: Vec<_> = views(&t, 0.0).into_iter().flat_map(|v| v.image).collect();
        let field = distortion_field_difference_px(&c.intrinsics, &t, &seen).expect("invertible");
        // Six views with k3 free leave the coefficients loose; the field stays within 1 px.
        assert!(field < 1.0, "field {field}");
        assert_eq!(c.view_rms_px.len(), 6);
    }

    #[test]
    fn fixed_k3_stays_zero() {
        let mut t = truth();
        t.distortion[4] = 0.0;
        let opts = CalibrationOptions {
            fix_k3: true,
            ..Default::default()
        };
        let c = calibrate(&views(&t, 0.0), 640, 480, &opts).expect("calibrates");
        assert_eq!(c.intrinsics.distortion[4], 0.0);
        assert!((c.intrinsics.fx - t.fx).abs() < 1e-5);
    }

    #[test]
    fn too_few_and_degenerate_views_are_errors() {
        let t = truth();
        let vs = views(&t, 0.0);
        assert!(matches!(
            calibrate(&vs[..2], 640, 480, &CalibrationOptions::default()),
            Err(CalibrationError::TooFewViews {
                views: 2,
                minimum: 3
            })
        ));
        // The same view three times constrains nothing new.
        let same = vec![vs[0].clone(), vs[0].clone(), vs[0].clone()];
        assert!(calibrate(&same, 640, 480, &CalibrationOptions::default()).is_err());
    }

    #[test]
    fn board_pose_recovers_the_pose_through_distortion() {
        let t = truth();
        let cam = t.camera_model("t").expect("valid");
        let board = Checkerboard::default();
        for pose in poses() {
            let corners: Vec<_> = board
                .corners_3d()
                .iter()
                .map(|p| {
                    cam.project(&(pose * nalgebra::Point3::from(*p)).coords)
                        .expect("front")
                })
                .collect();
            let got = board_pose(&t, &board, &corners).expect("pose");
            assert!(
                (got.target_to_camera.translation.vector - pose.translation.vector).norm() < 1e-9
            );
            assert!(rotation_angle_between(&got.target_to_camera.rotation, &pose.rotation) < 1e-9);
            assert!(got.rms_px < 1e-8);
        }
        assert!(board_pose(&t, &board, &[Vector2::new(1.0, 2.0)]).is_err());
    }
}
