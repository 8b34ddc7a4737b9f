//! Calibrated pinhole camera with OpenCV radial-tangential distortion
//! (paper B §5.7, eq. 29; SPEC §2).
//!
//! A point `P` in the robot base frame (m) is seen at pixel `(u, v)`:
//!
//! ```text
//! p = Rᵀ (P − t)                         camera frame: x right, y down, z forward
//! x' = p.x / p.z,  y' = p.y / p.z,  r² = x'² + y'²
//! radial = 1 + k1 r² + k2 r⁴ + k3 r⁶
//! x'' = x'·radial + 2 p1 x' y' + p2 (r² + 2 x'²)
//! y'' = y'·radial + p1 (r² + 2 y'²) + 2 p2 x' y'
//! u = fx x'' + cx,  v = fy y'' + cy      (px)
//! ```
//!
//! `R` is the configured `orientation` (rotation camera → base) and `t` the configured
//! `position` (camera origin in the base frame). Eq. 29 of paper B writes the same with
//! `K = [[fx, 0, m0], [0, fy, n0], [0, 0, 1]]` and `[R | T]` world → camera.
//! Pixel coordinates are continuous: the image spans `[0, width] × [0, height]`.
//!
//! Undistortion (pixel → normalized ray) inverts the polynomial with Newton's method on
//! the 2×2 Jacobian; it reports failure instead of returning a wrong ray.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Quaternion, UnitQuaternion, Vector2, Vector3};

use super::config::CameraConfig;

/// Why a camera model could not be built or a pixel could not be undistorted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CameraModelError {
    /// A configured value is out of range (the config validation normally catches this).
    #[error("camera `{camera}`: {key} is {value}; {what}")]
    BadParameter {
        /// Camera name.
        camera: String,
        /// Which parameter.
        key: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        what: &'static str,
    },
    /// Newton's iteration for the inverse distortion did not converge at this pixel.
    #[error(
        "camera `{camera}`: cannot undistort pixel ({u:.2}, {v:.2}); the distortion \
         coefficients are not invertible there"
    )]
    Undistort {
        /// Camera name.
        camera: String,
        /// Pixel x.
        u: f64,
        /// Pixel y.
        v: f64,
    },
}

/// Intrinsics of a camera: image size, focal lengths, principal point (continuous pixel
/// convention) and distortion `[k1, k2, p1, p2, k3]`. [`CameraModel`] holds them and
/// calibration (`crate::calibrate::zhang`) produces them; in `[[cameras]]` the keys stay
/// flat (`width`, `height`, `fx`, `fy`, `cx`, `cy`, `distortion`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length x (px).
    pub fx: f64,
    /// Focal length y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
}

impl Intrinsics {
    /// The intrinsics of a `[[cameras]]` entry.
    pub fn from_config(c: &CameraConfig) -> Self {
        Intrinsics {
            width: c.width,
            height: c.height,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            distortion: c.distortion,
        }
    }

    /// `A = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// A camera model with these intrinsics at the base origin (camera frame = base frame),
    /// so that `project` maps camera-frame points.
    pub fn camera_model(&self, name: &str) -> Result<CameraModel, CameraModelError> {
        CameraModel::new(name, *self, [0.0; 3], [0.0, 0.0, 0.0, 1.0], 78.0)
    }
}

/// A calibrated camera: intrinsics (with distortion) and pose in the base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    /// Name from the config.
    pub name: String,
    /// Image size, focal lengths, principal point, distortion.
    pub intrinsics: Intrinsics,
    /// Rotation camera → base.
    pub rotation: UnitQuaternion<f64>,
    /// Camera origin in the base frame (m).
    pub position: Vector3<f64>,
    /// Diagonal view angle (rad), for the paper's method.
    pub fov_diagonal: f64,
    /// `rotation` as a matrix (cached).
    r: Matrix3<f64>,
}

impl CameraModel {
    /// Builds the model from a `[[cameras]]` entry; the quaternion is normalized.
    pub fn from_config(c: &CameraConfig) -> Result<Self, CameraModelError> {
        Self::new(
            &c.name,
            Intrinsics::from_config(c),
            c.position,
            c.orientation,
            c.fov_diagonal_deg,
        )
    }

    /// Builds the model of camera `name` from its intrinsics, its `position` (camera origin
    /// in the base frame, m), its `orientation` `[qx, qy, qz, qw]` (camera → base, normalized
    /// here) and its diagonal view angle (deg).
    pub fn new(
        name: &str,
        intrinsics: Intrinsics,
        position: [f64; 3],
        orientation: [f64; 4],
        fov_diagonal_deg: f64,
    ) -> Result<Self, CameraModelError> {
        let bad = |key, value, what| CameraModelError::BadParameter {
            camera: name.to_string(),
            key,
            value,
            what,
        };
        let k = &intrinsics;
        for (key, v) in [("fx", k.fx), ("fy", k.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(key, v, "must be a finite number > 0"));
            }
        }
        for (key, v) in [("cx", k.cx), ("cy", k.cy)] {
            if !v.is_finite() {
                return Err(bad(key, v, "must be finite"));
            }
        }
        if k.width == 0 || k.height == 0 {
            return Err(bad(
                "width/height",
                f64::from(k.width.min(k.height)),
                "must be > 0",
            ));
        }
        if k.distortion.iter().any(|d| !d.is_finite()) {
            return Err(bad("distortion", f64::NAN, "must be finite"));
        }
        if position.iter().any(|p| !p.is_finite()) {
            return Err(bad("position", f64::NAN, "must be finite"));
        }
        let [qx, qy, qz, qw] = orientation;
        let q = Quaternion::new(qw, qx, qy, qz);
        let norm = q.norm();
        if !(norm.is_finite() && norm > 0.5) {
            return Err(bad(
                "orientation",
                norm,
                "must be a unit quaternion [qx, qy, qz, qw]",
            ));
        }
        let rotation = UnitQuaternion::from_quaternion(q);
        Ok(CameraModel {
            name: name.to_string(),
            intrinsics,
            rotation,
            position: Vector3::from(position),
            fov_diagonal: fov_diagonal_deg.to_radians(),
            r: rotation.to_rotation_matrix().into_inner(),
        })
    }

    /// Rotation camera → base as a matrix (its columns are the camera axes in the base frame).
    pub fn rotation_matrix(&self) -> &Matrix3<f64> {
        &self.r
    }

    /// Base-frame point → camera-frame point (m).
    pub fn to_camera(&self, p_base: &Vector3<f64>) -> Vector3<f64> {
        self.r.transpose() * (p_base - self.position)
    }

    /// Camera-frame point → base-frame point (m).
    pub fn to_base(&self, p_cam: &Vector3<f64>) -> Vector3<f64> {
        self.r * p_cam + self.position
    }

    /// Applies the distortion polynomial to normalized coordinates `(x', y')`.
    pub fn distort(&self, n: &Vector2<f64>) -> Vector2<f64> {
        self.distort_with_jacobian(n).0
    }

    /// Distortion and its Jacobian `∂(x'', y'')/∂(x', y')`.
    pub fn distort_with_jacobian(&self, n: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let [k1, k2, p1, p2, k3] = self.intrinsics.distortion;
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // d(radial)/d(r²)
        let dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        // ∂r²/∂x = 2x, ∂r²/∂y = 2y
        let dxd_dx = radial + x * dradial * 2.0 * x + 2.0 * p1 * y + p2 * 6.0 * x;
        let dxd_dy = x * dradial * 2.0 * y + 2.0 * p1 * x + p2 * 2.0 * y;
        let dyd_dx = y * dradial * 2.0 * x + p1 * 2.0 * x + 2.0 * p2 * y;
        let dyd_dy = radial + y * dradial * 2.0 * y + p1 * 6.0 * y + 2.0 * p2 * x;
        (
            Vector2::new(xd, yd),
            Matrix2::new(dxd_dx, dxd_dy, dyd_dx, dyd_dy),
        )
    }

    /// Camera-frame point → pixel; `None` when the point is not in front of the camera.
    pub fn project_camera(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p.z.is_nan() || p.z <= 1e-9 {
            return None;
        }
        let d = self.distort(&Vector2::new(p.x / p.z, p.y / p.z));
        let k = &self.intrinsics;
        Some(Vector2::new(k.fx * d.x + k.cx, k.fy * d.y + k.cy))
    }

    /// Base-frame point → pixel; `None` when the point is not in front of the camera.
    pub fn project(&self, p_base: &Vector3<f64>) -> Option<Vector2<f64>> {
        self.project_camera(&self.to_camera(p_base))
    }

    /// Pixel of a base-frame point and the Jacobian `∂(u, v)/∂P` (px/m).
    pub fn project_with_jacobian(
        &self,
        p_base: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let p = self.to_camera(p_base);
        if p.z.is_nan() || p.z <= 1e-9 {
            return None;
        }
        let iz = 1.0 / p.z;
        let n = Vector2::new(p.x * iz, p.y * iz);
        let (d, jd) = self.distort_with_jacobian(&n);
        // ∂(x', y')/∂p
        let jn = Matrix2x3::new(iz, 0.0, -p.x * iz * iz, 0.0, iz, -p.y * iz * iz);
        let k = &self.intrinsics;
        let jk = Matrix2::new(k.fx, 0.0, 0.0, k.fy);
        let j = jk * jd * jn * self.r.transpose();
        Some((Vector2::new(k.fx * d.x + k.cx, k.fy * d.y + k.cy), j))
    }

    /// Pixel → undistorted normalized coordinates `(x', y')` (the ray `(x', y', 1)` in the
    /// camera frame).
    pub fn undistort(&self, pixel: &Vector2<f64>) -> Result<Vector2<f64>, CameraModelError> {
        self.undistort_from(pixel, None)
    }

    /// [`CameraModel::undistort`] with Newton's iteration started at `guess` (e.g. the
    /// neighbouring pixel's answer) instead of the distorted point.
    pub fn undistort_from(
        &self,
        pixel: &Vector2<f64>,
        guess: Option<Vector2<f64>>,
    ) -> Result<Vector2<f64>, CameraModelError> {
        let k = &self.intrinsics;
        let target = Vector2::new((pixel.x - k.cx) / k.fx, (pixel.y - k.cy) / k.fy);
        let fail = || CameraModelError::Undistort {
            camera: self.name.clone(),
            u: pixel.x,
            v: pixel.y,
        };
        if !(target.x.is_finite() && target.y.is_finite()) {
            return Err(fail());
        }
        if k.distortion.iter().all(|&d| d == 0.0) {
            return Ok(target);
        }
        // Newton's method on distort(n) = target, started at the distorted point.
        // Converges quadratically for the mild lenses of webcams; the residual is
        // checked so a fold of the polynomial far outside the image is reported.
        let mut n = guess
            .filter(|g| g.x.is_finite() && g.y.is_finite())
            .unwrap_or(target);
        for _ in 0..50 {
            let (d, j) = self.distort_with_jacobian(&n);
            let r = d - target;
            if r.norm() < 1e-13 {
                return Ok(n);
            }
            let step = j.try_inverse().ok_or_else(fail)? * r;
            n -= step;
            if !(n.x.is_finite() && n.y.is_finite()) {
                return Err(fail());
            }
        }
        let r = self.distort(&n) - target;
        if r.norm() < 1e-9 { Ok(n) } else { Err(fail()) }
    }

    /// Pixel → unit ray direction in the base frame.
    pub fn ray_base(&self, pixel: &Vector2<f64>) -> Result<Vector3<f64>, CameraModelError> {
        let n = self.undistort(pixel)?;
        Ok((self.r * Vector3::new(n.x, n.y, 1.0)).normalize())
    }

    /// Whether a pixel lies inside the image.
    pub fn contains(&self, pixel: &Vector2<f64>) -> bool {
        pixel.x >= 0.0
            && pixel.y >= 0.0
            && pixel.x <= f64::from(self.intrinsics.width)
            && pixel.y <= f64::from(self.intrinsics.height)
    }

    /// Optical axis (camera z) in the base frame.
    pub fn optical_axis(&self) -> Vector3<f64> {
        self.r.column(2).into_owned()
    }
}

/// Orientation `[qx, qy, qz, qw]` of a camera at `eye` looking at `target`, with image
/// "up" (−y) as close to `up` as possible.
pub fn look_at(eye: &Vector3<f64>, target: &Vector3<f64>, up: &Vector3<f64>) -> Option<[f64; 4]> {
    let z = (target - eye).try_normalize(1e-12)?;
    let x = z.cross(up).try_normalize(1e-12)?;
    let y = z.cross(&x);
    let m = Matrix3::from_columns(&[x, y, z]);
    let q = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m));
    Some([q.i, q.j, q.k, q.w])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    pub(crate) fn test_camera(distortion: [f64; 5]) -> CameraModel {
        CameraModel::from_config(&CameraConfig {
            name: "c".into(),
            width: 640,
            height: 480,
            fx: 494.0,
            fy: 496.0,
            cx: 321.0,
            cy: 238.5,
            distortion,
            position: [0.5, 0.2, 1.0],
            orientation: [0.0, 1.0, 0.0, 0.0],
            fov_diagonal_deg: 78.0,
        })
        .expect("valid camera")
    }

    #[test]
    fn projects_the_optical_axis_to_the_principal_point() {
        let c = test_camera([0.1, -0.2, 0.001, 0.002, 0.05]);
        let p = c.position + c.optical_axis() * 0.7;
        let uv = c.project(&p).expect("in front");
        assert!((uv.x - 321.0).abs() < 1e-9 && (uv.y - 238.5).abs() < 1e-9);
    }

    #[test]
    fn a_point_behind_the_camera_has_no_pixel() {
        let c = test_camera([0.0; 5]);
        let p = c.position - c.optical_axis();
        assert!(c.project(&p).is_none());
    }

    #[test]
    fn pinhole_matches_fx_x_over_z() {
        let c = test_camera([0.0; 5]);
        // Camera frame point (0.1, -0.05, 0.8).
        let p = c.to_base(&Vector3::new(0.1, -0.05, 0.8));
        let uv = c.project(&p).expect("in front");
        assert!((uv.x - (494.0 * 0.125 + 321.0)).abs() < 1e-9);
        assert!((uv.y - (496.0 * -0.0625 + 238.5)).abs() < 1e-9);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let c = test_camera([0.12, -0.25, 0.003, -0.002, 0.08]);
        let p = c.to_base(&Vector3::new(0.2, 0.1, 0.9));
        let (_, j) = c.project_with_jacobian(&p).expect("in front");
        let h = 1e-6;
        for k in 0..3 {
            let mut dp = Vector3::zeros();
            dp[k] = h;
            let fd =
                (c.project(&(p + dp)).expect("ok") - c.project(&(p - dp)).expect("ok")) / (2.0 * h);
            for r in 0..2 {
                assert!((fd[r] - j[(r, k)]).abs() < 1e-3, "{fd} vs {j}");
            }
        }
    }

    #[test]
    fn undistort_fails_cleanly_on_nan() {
        let c = test_camera([0.1, 0.0, 0.0, 0.0, 0.0]);
        assert!(c.undistort(&Vector2::new(f64::NAN, 3.0)).is_err());
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let eye = Vector3::new(1.0, 1.0, 1.0);
        let target = Vector3::new(0.5, 0.0, 0.2);
        let q = look_at(&eye, &target, &Vector3::z()).expect("not degenerate");
        let mut cfg = CameraConfig {
            name: "c".into(),
            width: 640,
            height: 480,
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
            distortion: [0.0; 5],
            position: [1.0, 1.0, 1.0],
            orientation: q,
            fov_diagonal_deg: 78.0,
        };
        let c = CameraModel::from_config(&cfg).expect("valid");
        let uv = c.project(&target).expect("in front");
        assert!((uv - Vector2::new(320.0, 240.0)).norm() < 1e-9);
        // A point above the target appears higher in the image (smaller v).
        let above = c.project(&(target + Vector3::z() * 0.1)).expect("in front");
        assert!(above.y < 240.0);
        cfg.orientation = [0.0, 0.0, 0.0, 0.0];
        assert!(CameraModel::from_config(&cfg).is_err());
    }

    proptest! {
        #[test]
        fn undistort_inverts_distort(
            x in -0.6f64..0.6, y in -0.45f64..0.45,
            k1 in -0.3f64..0.3, k2 in -0.3f64..0.3,
            p1 in -0.005f64..0.005, p2 in -0.005f64..0.005, k3 in -0.1f64..0.1,
        ) {
            let c = test_camera([k1, k2, p1, p2, k3]);
            let n = Vector2::new(x, y);
            let d = c.distort(&n);
            let k = &c.intrinsics;
            let px = Vector2::new(k.fx * d.x + k.cx, k.fy * d.y + k.cy);
            // A lens whose polynomial folds over inside this range is allowed to fail,
            // but never to return a wrong ray.
            if let Ok(back) = c.undistort(&px) {
                let again = c.distort(&back);
                prop_assert!((again - d).norm() < 1e-9);
            }
            // Mild lenses (|k1| small) always invert.
            if k1.abs() < 0.15 && k2.abs() < 0.1 && k3.abs() < 0.05 {
                let back = c.undistort(&px);
                prop_assert!(back.is_ok());
                prop_assert!((back.unwrap_or_default() - n).norm() < 1e-7);
            }
        }
    }
}
