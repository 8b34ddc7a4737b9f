//! Object position in the robot base frame from one box in each of two or more cameras
//! (SPEC §1–2): paper A's perpendicular method ([`paper`], eqs. (1)–(13); exactly the top
//! and the side camera) or calibrated triangulation from every camera that sees the
//! object ([`triangulate`], paper B eq. 29).
//!
//! Both measure the box centre. The first `[[cameras]]` entry is the top camera, the
//! second the side camera; any further entries join the calibrated method.
//! Positions in metres, base frame; errors in pixels.

pub mod evaluate;
pub mod paper;
pub mod shape;
pub mod triangulate;

use nalgebra::{Matrix3, Vector2, Vector3};

use super::bbox::BoundingBox;
use super::camera::{CameraModel, CameraModelError};
use super::config::{CameraConfig, LocalizationConfig, LocalizationMethod};
use triangulate::{TriangulateOptions, reprojection_error};

/// Why no position came out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LocalizeError {
    /// Fewer than two cameras are configured.
    #[error(
        "localization needs two [[cameras]] entries (first = top, second = side); the config has {found}"
    )]
    NotEnoughCameras {
        /// How many there are.
        found: usize,
    },
    /// Fewer than two cameras saw the object (calibrated triangulation needs two views).
    #[error("triangulation needs boxes from at least two cameras; {found} given")]
    NotEnoughViews {
        /// How many boxes were given.
        found: usize,
    },
    /// Paper A's method is the two-camera case: a box from the top and the side camera.
    #[error(
        "paper method: needs exactly the top and the side camera's boxes (the first two [[cameras]]); {found} boxes given{others}; use method \"calibrated\" for more cameras"
    )]
    PaperNeedsTopAndSide {
        /// How many boxes were given.
        found: usize,
        /// `", from cameras …"` naming the others, or empty.
        others: String,
    },
    /// A box names a camera index that is not configured.
    #[error("box for camera {index}: only {cameras} [[cameras]] are configured")]
    NoSuchCamera {
        /// The index given.
        index: usize,
        /// How many cameras there are.
        cameras: usize,
    },
    /// A camera entry is not usable.
    #[error(transparent)]
    Camera(#[from] CameraModelError),
    /// A box is degenerate or not finite.
    #[error("camera `{camera}`: box {bbox} is degenerate or not finite")]
    InvalidBox {
        /// Camera name.
        camera: String,
        /// The box.
        bbox: BoundingBox,
    },
    /// A box touches its image's border: the object is cut by it, and the box's centre is
    /// not the object's.
    #[error(
        "camera `{camera}`: box {bbox} lies within {margin_px} px of the image border (localization.border_margin_px): the object is cut by the border"
    )]
    AtImageBorder {
        /// Camera name.
        camera: String,
        /// The box.
        bbox: BoundingBox,
        /// `border_margin_px`.
        margin_px: f64,
    },
    /// A measured pixel is not finite.
    #[error("camera `{camera}`: the measured pixel is not finite")]
    NonFinite {
        /// Camera name.
        camera: String,
    },
    /// Paper method: `1 − a·b ≈ 0` in eqs. (7)–(8), no unique solution.
    #[error(
        "paper method: eqs. (7)-(8) are singular (1 - a*b = {det:.3e}); the boxes cannot belong to one object"
    )]
    Singular {
        /// `1 − a·b`.
        det: f64,
    },
    /// Paper method: a distance came out non-positive.
    #[error(
        "paper method: distance {which} = {value:.4} m is not positive; check H, D and the boxes"
    )]
    NonPositiveDistance {
        /// `d1 (top)` or `d2 (side)`.
        which: &'static str,
        /// Its value (m).
        value: f64,
    },
    /// Paper method: X from the top camera and from the side camera disagree.
    #[error(
        "paper method: X from the top camera ({x_top:.4} m) and the side camera ({x_side:.4} m) differ by more than {tolerance} m; the boxes do not see the same object"
    )]
    InconsistentX {
        /// `C_X^T` (m).
        x_top: f64,
        /// `C_X^S` (m).
        x_side: f64,
        /// `x_tolerance_m`.
        tolerance: f64,
    },
    /// Triangulation: the two rays are (nearly) parallel.
    #[error("triangulation: the two viewing rays are (nearly) parallel; no unique point")]
    ParallelRays,
    /// Triangulation: the point lies behind a camera.
    #[error(
        "triangulation: the point lies behind camera `{camera}`; the boxes do not see the same object"
    )]
    BehindCamera {
        /// Camera name.
        camera: String,
    },
    /// The refined point still reprojects badly.
    #[error(
        "triangulation: reprojection error {error_px:.2} px exceeds {limit_px} px; the boxes do not see the same object (or the calibration is off)"
    )]
    ReprojectionTooLarge {
        /// RMS error (px).
        error_px: f64,
        /// `max_reprojection_error_px`.
        limit_px: f64,
    },
}

/// A localized object.
#[derive(Debug, Clone, PartialEq)]
pub struct Localization {
    /// Position in the base frame (m).
    pub position: Vector3<f64>,
    /// Which method produced it.
    pub method: LocalizationMethod,
    /// RMS reprojection error of `position` through both calibrated cameras (px);
    /// `NaN` when the point lies behind a camera's model.
    pub reprojection_error_px: f64,
    /// First-order covariance of `position` (m²) for box-centre noise of
    /// `pixel_std_px` (px, 1σ).
    pub covariance: Matrix3<f64>,
}

impl Localization {
    /// Standard deviation per axis (m).
    pub fn std_m(&self) -> Vector3<f64> {
        self.covariance.diagonal().map(|v| v.max(0.0).sqrt())
    }
}

/// Localizes objects from the boxes of two or more cameras with the configured method.
#[derive(Debug, Clone)]
pub struct Localizer {
    config: LocalizationConfig,
    top: CameraModel,
    side: CameraModel,
    /// Cameras after the first two (calibrated method only).
    further: Vec<CameraModel>,
}

impl Localizer {
    /// From `[[cameras]]` (first = top, second = side, any further ones for the calibrated
    /// method) and `[localization]`.
    pub fn new(
        cameras: &[CameraConfig],
        config: &LocalizationConfig,
    ) -> Result<Self, LocalizeError> {
        let [top, side, further @ ..] = cameras else {
            return Err(LocalizeError::NotEnoughCameras {
                found: cameras.len(),
            });
        };
        Ok(Localizer {
            config: config.clone(),
            top: CameraModel::from_config(top)?,
            side: CameraModel::from_config(side)?,
            further: further
                .iter()
                .map(CameraModel::from_config)
                .collect::<Result<_, _>>()?,
        })
    }

    /// The top camera's model.
    pub fn top(&self) -> &CameraModel {
        &self.top
    }

    /// The side camera's model.
    pub fn side(&self) -> &CameraModel {
        &self.side
    }

    /// How many cameras (at least two).
    pub fn camera_count(&self) -> usize {
        2 + self.further.len()
    }

    /// Camera `index` in `[[cameras]]` order (0 = top, 1 = side).
    pub fn camera(&self, index: usize) -> Option<&CameraModel> {
        match index {
            0 => Some(&self.top),
            1 => Some(&self.side),
            k => self.further.get(k - 2),
        }
    }

    /// The method of `[localization]`.
    pub fn method(&self) -> LocalizationMethod {
        self.config.method
    }

    /// With the method of the config, from `(camera index, box)` pairs, one per camera
    /// that sees the object (indices in `[[cameras]]` order, each at most once).
    pub fn localize_views(
        &self,
        views: &[(usize, BoundingBox)],
    ) -> Result<Localization, LocalizeError> {
        self.localize_views_with(self.config.method, views)
    }

    /// With a given method, from `(camera index, box)` pairs. Paper A's method takes
    /// exactly the top (0) and the side (1) camera's boxes; the calibrated method
    /// triangulates from every view given (at least two).
    ///
    /// Boxes within `border_margin_px` of their image's border are left out first
    /// ([`Localizer::whole_views`]).
    pub fn localize_views_with(
        &self,
        method: LocalizationMethod,
        views: &[(usize, BoundingBox)],
    ) -> Result<Localization, LocalizeError> {
        let whole = self.whole_views(method, views)?;
        self.localize_whole_views(method, &whole)
    }

    /// The views whose boxes are clear of their image's border by `border_margin_px`; an
    /// [`LocalizeError::AtImageBorder`] when leaving the others out leaves too few for the
    /// method (paper: the top and the side camera; calibrated: two cameras).
    pub fn whole_views(
        &self,
        method: LocalizationMethod,
        views: &[(usize, BoundingBox)],
    ) -> Result<Vec<(usize, BoundingBox)>, LocalizeError> {
        let mut cut = None;
        let mut whole = Vec::with_capacity(views.len());
        for &(index, b) in views {
            match self.camera(index) {
                Some(camera) if self.at_border(camera, &b) => {
                    cut.get_or_insert((camera, b, index));
                }
                _ => whole.push((index, b)),
            }
        }
        let Some((camera, bbox, index)) = cut else {
            return Ok(whole);
        };
        let enough = match method {
            LocalizationMethod::Paper => index >= 2,
            LocalizationMethod::Calibrated => whole.len() >= 2,
        };
        if enough {
            Ok(whole)
        } else {
            Err(LocalizeError::AtImageBorder {
                camera: camera.name.clone(),
                bbox,
                margin_px: self.config.border_margin_px,
            })
        }
    }

    /// Whether box `b` lies within `border_margin_px` of `camera`'s image border.
    fn at_border(&self, camera: &CameraModel, b: &BoundingBox) -> bool {
        let m = self.config.border_margin_px;
        b.xmin <= m
            || b.ymin <= m
            || b.xmax >= f64::from(camera.intrinsics.width) - m
            || b.ymax >= f64::from(camera.intrinsics.height) - m
    }

    /// [`Localizer::localize_views_with`] without the border check (the shape correction
    /// re-localizes shifted copies of boxes already checked).
    fn localize_whole_views(
        &self,
        method: LocalizationMethod,
        views: &[(usize, BoundingBox)],
    ) -> Result<Localization, LocalizeError> {
        let (mut top, mut side) = (None, None);
        for (index, b) in views {
            match index {
                0 => top = Some(*b),
                1 => side = Some(*b),
                _ => {}
            }
        }
        if let ([_, _], Some(t), Some(s)) = (views, top, side) {
            return self.localize_pair(method, &t, &s);
        }
        if method == LocalizationMethod::Paper {
            let others: Vec<String> = views
                .iter()
                .filter(|(i, _)| *i >= 2)
                .map(|(i, _)| match self.camera(*i) {
                    Some(c) => format!("`{}`", c.name),
                    None => format!("#{i}"),
                })
                .collect();
            return Err(LocalizeError::PaperNeedsTopAndSide {
                found: views.len(),
                others: if others.is_empty() {
                    String::new()
                } else {
                    format!(", from cameras {}", others.join(", "))
                },
            });
        }
        let mut cameras = Vec::with_capacity(views.len());
        let mut pixels = Vec::with_capacity(views.len());
        for (index, b) in views {
            let cam = self.camera(*index).ok_or(LocalizeError::NoSuchCamera {
                index: *index,
                cameras: self.camera_count(),
            })?;
            if !b.is_valid() {
                return Err(LocalizeError::InvalidBox {
                    camera: cam.name.clone(),
                    bbox: *b,
                });
            }
            let (x, y) = b.centre();
            cameras.push(cam);
            pixels.push(Vector2::new(x, y));
        }
        self.calibrated(&cameras, &pixels)
    }

    /// Calibrated triangulation from the views, refused above the reprojection limit.
    fn calibrated(
        &self,
        cameras: &[&CameraModel],
        pixels: &[Vector2<f64>],
    ) -> Result<Localization, LocalizeError> {
        let t = triangulate::triangulate_views(
            cameras,
            pixels,
            &TriangulateOptions {
                pixel_std_px: self.config.calibrated.pixel_std_px,
                max_iterations: self.config.calibrated.max_iterations,
            },
        )?;
        let limit = self.config.calibrated.max_reprojection_error_px;
        if t.reprojection_error_px.is_nan() || t.reprojection_error_px > limit {
            return Err(LocalizeError::ReprojectionTooLarge {
                error_px: t.reprojection_error_px,
                limit_px: limit,
            });
        }
        Ok(Localization {
            position: t.position,
            method: LocalizationMethod::Calibrated,
            reprojection_error_px: t.reprojection_error_px,
            covariance: t.covariance,
        })
    }

    /// With the method of the config.
    pub fn localize(
        &self,
        top_box: &BoundingBox,
        side_box: &BoundingBox,
    ) -> Result<Localization, LocalizeError> {
        self.localize_with(self.config.method, top_box, side_box)
    }

    /// With a given method.
    ///
    /// A box within `border_margin_px` of its image's border is refused
    /// ([`LocalizeError::AtImageBorder`]).
    pub fn localize_with(
        &self,
        method: LocalizationMethod,
        top_box: &BoundingBox,
        side_box: &BoundingBox,
    ) -> Result<Localization, LocalizeError> {
        for (cam, b) in [(&self.top, top_box), (&self.side, side_box)] {
            if b.is_valid() && self.at_border(cam, b) {
                return Err(LocalizeError::AtImageBorder {
                    camera: cam.name.clone(),
                    bbox: *b,
                    margin_px: self.config.border_margin_px,
                });
            }
        }
        self.localize_pair(method, top_box, side_box)
    }

    /// [`Localizer::localize_with`] without the border check.
    fn localize_pair(
        &self,
        method: LocalizationMethod,
        top_box: &BoundingBox,
        side_box: &BoundingBox,
    ) -> Result<Localization, LocalizeError> {
        for (cam, b) in [(&self.top, top_box), (&self.side, side_box)] {
            if !b.is_valid() {
                return Err(LocalizeError::InvalidBox {
                    camera: cam.name.clone(),
                    bbox: *b,
                });
            }
        }
        let centre = |b: &BoundingBox| {
            let (x, y) = b.centre();
            Vector2::new(x, y)
        };
        let pixels = [centre(top_box), centre(side_box)];
        let sigma = self.config.calibrated.pixel_std_px;
        match method {
            LocalizationMethod::Paper => {
                let s =
                    paper::localize(&self.config.paper, &self.top, &self.side, top_box, side_box)?;
                let covariance = self.paper_covariance(top_box, side_box, sigma);
                Ok(Localization {
                    position: s.position,
                    method,
                    reprojection_error_px: reprojection_error(
                        [&self.top, &self.side],
                        pixels,
                        &s.position,
                    )
                    .unwrap_or(f64::NAN),
                    covariance,
                })
            }
            LocalizationMethod::Calibrated => self.calibrated(&[&self.top, &self.side], &pixels),
        }
    }

    /// `σ²·J·Jᵀ` with `J` the finite-difference Jacobian of the paper solution with
    /// respect to the four box-centre coordinates (shifting a box moves its centre).
    fn paper_covariance(
        &self,
        top_box: &BoundingBox,
        side_box: &BoundingBox,
        sigma: f64,
    ) -> Matrix3<f64> {
        let h = 0.25;
        let solve = |t: &BoundingBox, s: &BoundingBox| {
            paper::localize(&self.config.paper, &self.top, &self.side, t, s)
                .ok()
                .map(|s| s.position)
        };
        let shift = |b: &BoundingBox, dx: f64, dy: f64| {
            BoundingBox::new(b.xmin + dx, b.ymin + dy, b.xmax + dx, b.ymax + dy)
        };
        let mut cov = Matrix3::zeros();
        for k in 0..4 {
            let (dx, dy) = if k % 2 == 0 { (h, 0.0) } else { (0.0, h) };
            let (tp, sp, tm, sm) = if k < 2 {
                (
                    shift(top_box, dx, dy),
                    *side_box,
                    shift(top_box, -dx, -dy),
                    *side_box,
                )
            } else {
                (
                    *top_box,
                    shift(side_box, dx, dy),
                    *top_box,
                    shift(side_box, -dx, -dy),
                )
            };
            match (solve(&tp, &sp), solve(&tm, &sm)) {
                (Some(a), Some(b)) => {
                    let col = (a - b) / (2.0 * h);
                    cov += col * col.transpose();
                }
                _ => return Matrix3::from_diagonal_element(f64::INFINITY),
            }
        }
        cov * sigma * sigma
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::config::embedded_sim_vision;

    #[test]
    fn sim_config_h_and_d_match_its_camera_poses() {
        let config = embedded_sim_vision();
        let loc = Localizer::new(&config.cameras, &config.localization).expect("two cameras");
        let (top, side) = (loc.top(), loc.side());
        // H: along the top camera's axis from the top camera to the side camera's axis.
        let h = (side.position - top.position).dot(&top.optical_axis());
        // D: along the side camera's axis from the side camera to the top camera's axis.
        let d = (top.position - side.position).dot(&side.optical_axis());
        assert!((h - config.localization.paper.h_m).abs() < 1e-6, "H = {h}");
        assert!((d - config.localization.paper.d_m).abs() < 1e-6, "D = {d}");
        // The side camera sits on the top camera's X^T = 0 plane and looks along +Y^T.
        assert!((side.position.x - top.position.x).abs() < 1e-9);
    }

    /// The sim's two cameras and a copy of the top one named `again`.
    fn with_a_third_camera(config: &crate::vision::config::EmbeddedSimVision) -> Localizer {
        let mut cameras = config.cameras.clone();
        let mut third = cameras[0].clone();
        third.name = "again".into();
        cameras.push(third);
        Localizer::new(&cameras, &config.localization).expect("three cameras")
    }

    #[test]
    fn views_of_the_first_two_cameras_give_the_two_camera_result_and_paper_refuses_others() {
        let config = embedded_sim_vision();
        let loc = with_a_third_camera(&config);
        assert_eq!(loc.camera_count(), 3);
        let p = Vector3::new(0.6, 0.4, 0.1);
        let b = |k: usize| {
            let uv = loc.camera(k).and_then(|c| c.project(&p)).expect("seen");
            BoundingBox::from_centre(uv.x, uv.y, 30.0, 30.0)
        };
        let two = loc.localize(&b(0), &b(1)).expect("two views");
        let views = loc
            .localize_views(&[(0, b(0)), (1, b(1))])
            .expect("two views");
        assert_eq!(two, views);
        let three = loc
            .localize_views(&[(0, b(0)), (1, b(1)), (2, b(2))])
            .expect("three views");
        assert!((three.position - p).norm() < 1e-6, "{}", three.position);
        let e = loc
            .localize_views_with(
                LocalizationMethod::Paper,
                &[(0, b(0)), (1, b(1)), (2, b(2))],
            )
            .unwrap_err();
        assert!(
            matches!(e, LocalizeError::PaperNeedsTopAndSide { found: 3, .. })
                && e.to_string().contains("`again`"),
            "{e}"
        );
        let e = loc.localize_views(&[(2, b(2))]).unwrap_err();
        assert!(
            matches!(e, LocalizeError::NotEnoughViews { found: 1 }),
            "{e}"
        );
        let e = loc.localize_views(&[(0, b(0)), (7, b(0))]).unwrap_err();
        assert!(
            matches!(
                e,
                LocalizeError::NoSuchCamera {
                    index: 7,
                    cameras: 3
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn needs_two_cameras() {
        let e = Localizer::new(&[], &LocalizationConfig::default()).unwrap_err();
        assert!(matches!(e, LocalizeError::NotEnoughCameras { found: 0 }));
    }

    #[test]
    fn sim_config_localizes_the_top_cameras_axis_point_with_both_methods() {
        let config = embedded_sim_vision();
        let loc = Localizer::new(&config.cameras, &config.localization).expect("two cameras");
        let p = Vector3::new(0.64, 0.375, 0.2);
        let tb = loc.top().project(&p).expect("top");
        let sb = loc.side().project(&p).expect("side");
        let tb = BoundingBox::from_centre(tb.x, tb.y, 30.0, 30.0);
        let sb = BoundingBox::from_centre(sb.x, sb.y, 30.0, 30.0);
        let c = loc
            .localize_with(LocalizationMethod::Calibrated, &tb, &sb)
            .expect("calibrated");
        assert!((c.position - p).norm() < 1e-6, "{}", c.position);
        let s = c.std_m();
        assert!(s.iter().all(|&v| v > 0.0 && v < 0.01), "{s}");
        let q = loc
            .localize_with(LocalizationMethod::Paper, &tb, &sb)
            .expect("paper");
        assert!((q.position - p).norm() < 0.01, "{}", q.position);
        let s = q.std_m();
        assert!(s.iter().all(|&v| v > 0.0 && v < 0.01), "{s}");
    }

    #[test]
    fn boxes_at_the_image_border_are_refused_or_left_out() {
        let config = embedded_sim_vision();
        let loc = with_a_third_camera(&config);
        let p = Vector3::new(0.6, 0.4, 0.1);
        let b = |k: usize| {
            let uv = loc.camera(k).and_then(|c| c.project(&p)).expect("seen");
            BoundingBox::from_centre(uv.x, uv.y, 30.0, 30.0)
        };
        let top = loc.top();
        let (w, h) = (
            f64::from(top.intrinsics.width),
            f64::from(top.intrinsics.height),
        );
        let margin = config.localization.border_margin_px;
        assert!(margin > 0.0);
        // Cut on each side in turn: clipped exactly to the border, and just inside the margin.
        let at = |b: BoundingBox, side: usize, gap: f64| match side {
            0 => BoundingBox::new(gap, b.ymin, b.xmax, b.ymax),
            1 => BoundingBox::new(b.xmin, gap, b.xmax, b.ymax),
            2 => BoundingBox::new(b.xmin, b.ymin, w - gap, b.ymax),
            _ => BoundingBox::new(b.xmin, b.ymin, b.xmax, h - gap),
        };
        for side in 0..4 {
            for gap in [0.0, margin] {
                let cut = at(b(0), side, gap);
                for method in [LocalizationMethod::Paper, LocalizationMethod::Calibrated] {
                    let e = loc.localize_with(method, &cut, &b(1)).unwrap_err();
                    assert!(
                        matches!(&e, LocalizeError::AtImageBorder { camera, .. } if camera == &top.name),
                        "side {side}, gap {gap}: {e}"
                    );
                    let e = loc.localize_views_with(method, &[(0, cut), (1, b(1))]);
                    assert!(
                        matches!(e, Err(LocalizeError::AtImageBorder { .. })),
                        "{e:?}"
                    );
                }
                // With a third camera the calibrated method leaves the cut box out.
                let three = loc
                    .localize_views(&[(0, cut), (1, b(1)), (2, b(2))])
                    .expect("two whole views left");
                let two = loc.localize_views(&[(1, b(1)), (2, b(2))]).expect("two");
                assert_eq!(three, two);
            }
            // Just outside the margin the box is kept.
            let near = at(b(0), side, margin + 0.5);
            let views = [(0, near), (1, b(1))];
            for method in [LocalizationMethod::Paper, LocalizationMethod::Calibrated] {
                assert_eq!(loc.whole_views(method, &views), Ok(views.to_vec()));
            }
        }
        // A margin of 0 still refuses a box clipped exactly to the border.
        let mut zero = config.localization.clone();
        zero.border_margin_px = 0.0;
        let loc = Localizer::new(&config.cameras, &zero).expect("two cameras");
        let cut = at(b(0), 0, 0.0);
        assert!(matches!(
            loc.localize(&cut, &b(1)),
            Err(LocalizeError::AtImageBorder { .. })
        ));
        let views = [(0, at(b(0), 0, 0.5)), (1, b(1))];
        assert_eq!(
            loc.whole_views(LocalizationMethod::Calibrated, &views),
            Ok(views.to_vec())
        );
    }
}
