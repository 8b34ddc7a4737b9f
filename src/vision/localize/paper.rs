//! Paper A's localization with two perpendicular cameras (paper A §3.1–3.2,
//! eqs. (1)–(13); SPEC §1), with the coupled eqs. (7)–(8) solved exactly.
//!
//! Pixel offsets of the box centre from the image centre (px):
//!
//! ```text
//! u_T = (N1_T − (xmin_T + xmax_T))/2     v_T = (N2_T − (ymin_T + ymax_T))/2      top image
//! w_S = (N1_S − (xmin_S + xmax_S))/2     u_S = (N2_S − (ymin_S + ymax_S))/2      side image
//! ```
//!
//! Eqs. (3)–(4) measure X^T along the side image's N2 axis and Z^T along its N1 axis:
//! the side camera is mounted rolled by 90°, its image columns (`xmin_S`, `xmax_S`)
//! run along the top camera's depth axis and its rows along X^T. The side camera looks
//! along +Y^T from `Y^T = −D`, its optical axis at depth `Z^T = H` below the top camera
//! and at `X^T = 0` ("at the centre of the left boundary of the top camera's frame").
//!
//! With `k = tan(θ/N)` per pixel (paper; `θ` the diagonal view angle, `N` the diagonal
//! in px) or `k = 2·tan(θ/2)/N` (pinhole at the centre), eqs. (7)–(8) are
//! `d1 = H + a·d2`, `d2 = D + b·d1` with `a = w_S·k_S`, `b = v_T·k_T`; exactly:
//!
//! ```text
//! d1 = (H + a·D)/(1 − a·b),   d2 = D + b·d1                                   (m)
//! P_O^C = [d_x, d_y, d_z] = [u_T·k_T·d1, v_T·k_T·d1, d1]                     eqs. (9)–(12)
//! ```
//!
//! X is measured twice, `C_X^T = u_T·k_T·d1` (eq. 1) and `C_X^S = u_S·k_S·d2` (eq. 3);
//! their difference is the consistency check.
//!
//! The paper's top-camera frame is the optical frame (x right, y down, z forward)
//! turned 180° about the optical axis (`u_T > 0` is left of centre): `P_O^C =
//! diag(−1, −1, 1)·p_cam`. Eq. (13), corrected (SPEC §1), is then
//! `P_O^M = R_C^M·P_O^C + P_C^M` with `R_C^M = R_top·diag(−1, −1, 1)` and `R_top`,
//! `P_C^M` the top camera's configured `orientation` and `position`.
//!
//! The measured point is the box centre. For a round object seen from the side the
//! box centre is the projection of the silhouette's centre, not of the object's centre:
//! under perspective a sphere's silhouette centre lies slightly farther from the image
//! centre than its centre's projection (by about `r²/z²` of the offset), and a box on
//! the near surface of a bottle is biased towards the camera by up to its radius.

use nalgebra::Vector3;

use super::LocalizeError;
use crate::vision::bbox::BoundingBox;
use crate::vision::camera::CameraModel;
use crate::vision::config::{PaperLocalizationConfig, PixelAngle};

/// The paper's intermediate quantities and the result.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperSolution {
    /// Object position in the base frame (m), eq. (13).
    pub position: Vector3<f64>,
    /// `P_O^C = [d_x, d_y, d_z]` in the paper's top-camera frame (m), eq. (12).
    pub p_top: Vector3<f64>,
    /// Distance from the top camera (m), eq. (7).
    pub d1: f64,
    /// Distance from the side camera (m), eq. (8).
    pub d2: f64,
    /// X seen by the side camera, `C_X^S` (m), eq. (3).
    pub x_side: f64,
}

/// Per-pixel angle `k` (rad/px) of a camera.
pub fn pixel_angle(camera: &CameraModel, model: PixelAngle) -> f64 {
    let n = f64::from(camera.intrinsics.width).hypot(f64::from(camera.intrinsics.height));
    match model {
        PixelAngle::Paper => (camera.fov_diagonal / n).tan(),
        PixelAngle::Pinhole => 2.0 * (camera.fov_diagonal / 2.0).tan() / n,
    }
}

/// Localizes from a top box and a side box with paper A's method.
pub fn localize(
    params: &PaperLocalizationConfig,
    top: &CameraModel,
    side: &CameraModel,
    top_box: &BoundingBox,
    side_box: &BoundingBox,
) -> Result<PaperSolution, LocalizeError> {
    for (cam, b) in [(top, top_box), (side, side_box)] {
        if !b.is_valid() {
            return Err(LocalizeError::InvalidBox {
                camera: cam.name.clone(),
                bbox: *b,
            });
        }
    }
    let k_t = pixel_angle(top, params.pixel_angle);
    let k_s = pixel_angle(side, params.pixel_angle);
    let u_t = (f64::from(top.intrinsics.width) - (top_box.xmin + top_box.xmax)) / 2.0;
    let v_t = (f64::from(top.intrinsics.height) - (top_box.ymin + top_box.ymax)) / 2.0;
    let w_s = (f64::from(side.intrinsics.width) - (side_box.xmin + side_box.xmax)) / 2.0;
    let u_s = (f64::from(side.intrinsics.height) - (side_box.ymin + side_box.ymax)) / 2.0;

    let a = w_s * k_s;
    let b = v_t * k_t;
    let det = 1.0 - a * b;
    if det.is_nan() || det.abs() <= 1e-6 {
        return Err(LocalizeError::Singular { det });
    }
    let d1 = (params.h_m + a * params.d_m) / det;
    let d2 = params.d_m + b * d1;
    for (which, value) in [("d1 (top)", d1), ("d2 (side)", d2)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(LocalizeError::NonPositiveDistance { which, value });
        }
    }
    let dx = u_t * k_t * d1;
    let dy = v_t * k_t * d1;
    let x_side = u_s * k_s * d2;
    let x_gap = (dx - x_side).abs();
    if x_gap.is_nan() || x_gap > params.x_tolerance_m {
        return Err(LocalizeError::InconsistentX {
            x_top: dx,
            x_side,
            tolerance: params.x_tolerance_m,
        });
    }
    let p_top = Vector3::new(dx, dy, d1);
    // P_O^C → optical frame (x right, y down): diag(−1, −1, 1).
    let p_cam = Vector3::new(-dx, -dy, d1);
    Ok(PaperSolution {
        position: top.to_base(&p_cam),
        p_top,
        d1,
        d2,
        x_side,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::config::CameraConfig;

    /// The paper's rig with ideal (distortion-free) pinhole cameras, 78° diagonal view.
    fn rig(h: f64, d: f64) -> (CameraModel, CameraModel) {
        let f = 400.0 / (39f64.to_radians()).tan();
        let top = CameraModel::from_config(&CameraConfig {
            name: "top".into(),
            width: 640,
            height: 480,
            fx: f,
            fy: f,
            cx: 320.0,
            cy: 240.0,
            distortion: [0.0; 5],
            position: [0.64, 0.375, 1.065],
            orientation: [0.0, 1.0, 0.0, 0.0],
            fov_diagonal_deg: 78.0,
        })
        .expect("top");
        // Side camera: columns along +z_base, rows along −x_base, looking along −y_base.
        let m = nalgebra::Matrix3::from_columns(&[Vector3::z(), -Vector3::x(), -Vector3::y()]);
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(
            &nalgebra::Rotation3::from_matrix_unchecked(m),
        );
        let side = CameraModel::from_config(&CameraConfig {
            name: "side".into(),
            position: [0.64, 0.375 + d, 1.065 - h],
            orientation: [q.i, q.j, q.k, q.w],
            ..CameraConfig {
                name: String::new(),
                width: 640,
                height: 480,
                fx: f,
                fy: f,
                cx: 320.0,
                cy: 240.0,
                distortion: [0.0; 5],
                position: [0.0; 3],
                orientation: [0.0, 0.0, 0.0, 1.0],
                fov_diagonal_deg: 78.0,
            }
        })
        .expect("side");
        (top, side)
    }

    fn point_box(c: &CameraModel, p: &Vector3<f64>) -> BoundingBox {
        let uv = c.project(p).expect("visible");
        BoundingBox::from_centre(uv.x, uv.y, 20.0, 20.0)
    }

    #[test]
    fn exact_solve_recovers_points_with_pinhole_angle() {
        let (top, side) = rig(0.865, 0.75);
        let params = PaperLocalizationConfig {
            pixel_angle: PixelAngle::Pinhole,
            ..PaperLocalizationConfig::default()
        };
        for p in [
            Vector3::new(0.64, 0.375, 0.2),
            Vector3::new(0.55, 0.2, 0.1),
            Vector3::new(0.75, 0.6, 0.3),
        ] {
            let s = localize(
                &params,
                &top,
                &side,
                &point_box(&top, &p),
                &point_box(&side, &p),
            )
            .expect("solves");
            assert!((s.position - p).norm() < 1e-9, "{} vs {p}", s.position);
            assert!((s.p_top.x - s.x_side).abs() < 1e-9);
        }
    }

    #[test]
    fn paper_angle_underestimates_offsets_by_about_19_percent() {
        let (top, side) = rig(0.865, 0.75);
        let p = Vector3::new(0.64, 0.375, 0.2);
        let off = Vector3::new(0.64 + 0.2, 0.375, 0.2);
        let params = PaperLocalizationConfig::default();
        let s0 = localize(
            &params,
            &top,
            &side,
            &point_box(&top, &p),
            &point_box(&side, &p),
        )
        .expect("centre");
        // On both optical axes k does not matter.
        assert!((s0.position - p).norm() < 1e-9);
        let s = localize(
            &params,
            &top,
            &side,
            &point_box(&top, &off),
            &point_box(&side, &off),
        )
        .expect("off axis");
        let ratio = (s.position.x - 0.64) / 0.2;
        let expect = pixel_angle(&top, PixelAngle::Paper) / pixel_angle(&top, PixelAngle::Pinhole);
        assert!((ratio - expect).abs() < 1e-9, "{ratio} vs {expect}");
        assert!((0.8..0.86).contains(&ratio));
    }

    #[test]
    fn rejects_inconsistent_x_and_bad_boxes() {
        let (top, side) = rig(0.865, 0.75);
        let p = Vector3::new(0.64, 0.375, 0.2);
        let q = Vector3::new(0.84, 0.375, 0.2);
        let params = PaperLocalizationConfig {
            pixel_angle: PixelAngle::Pinhole,
            ..PaperLocalizationConfig::default()
        };
        let e = localize(
            &params,
            &top,
            &side,
            &point_box(&top, &p),
            &point_box(&side, &q),
        )
        .unwrap_err();
        assert!(matches!(e, LocalizeError::InconsistentX { .. }), "{e}");
        let bad = BoundingBox::new(10.0, 10.0, f64::NAN, 20.0);
        let e = localize(&params, &top, &side, &bad, &point_box(&side, &p)).unwrap_err();
        assert!(matches!(e, LocalizeError::InvalidBox { .. }), "{e}");
    }

    #[test]
    fn rejects_a_singular_system() {
        let (top, side) = rig(0.865, 0.75);
        let params = PaperLocalizationConfig::default();
        let k = pixel_angle(&top, PixelAngle::Paper);
        // a·b = 1: w_S·k·v_T·k = 1 with w_S = v_T = 1/k.
        let off = 1.0 / k;
        let top_box = BoundingBox::from_centre(320.0, 240.0 - off, 10.0, 10.0);
        let side_box = BoundingBox::from_centre(320.0 - off, 240.0, 10.0, 10.0);
        let e = localize(&params, &top, &side, &top_box, &side_box).unwrap_err();
        assert!(
            matches!(
                e,
                LocalizeError::Singular { .. } | LocalizeError::NonPositiveDistance { .. }
            ),
            "{e}"
        );
    }
}
