//! Arm poses for an eye-to-hand calibration: varied, reachable, board in view.
//!
//! A pose `q` qualifies when
//! - `q` lies inside the joint limits by [`PosePlanOptions::joint_margin_rad`];
//! - the flange is at least `min_flange_height_m` above the base plane (the table), at least
//!   `min_radius_m` from the base's z axis, and every board point above `min_board_height_m`;
//! - the board, at `T_base_board = T_base_flange(q) · T_flange_board`, turns its printed side
//!   to the camera: the angle between the board normal `n = R_board ẑ` and the direction from
//!   the board centre to the camera is at most `max_tilt_deg`;
//! - every board point (inner corners and outline) projects inside the image with a margin
//!   of `margin_px`, and a square spans at least `min_square_px` pixels
//!   (`f · s / d ≥ min_square_px`, `d` the distance of the board centre).
//!
//! Candidates are drawn uniformly within the joint limits (rejection sampling; forward
//! kinematics costs about a microsecond). From the qualifying ones, `count` poses are picked
//! by farthest-point sampling on the board orientation (the geodesic angle
//! `∠(R_i, R_j)` between board rotations): each next pose is the candidate whose nearest
//! already-picked orientation is farthest away. The relative rotations then turn about
//! different axes, which the closed-form solution needs (see [`super::hand_eye`]).

use nalgebra::{Isometry3, Point3, Vector3};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use super::board::Checkerboard;
use super::hand_eye::{HandEyeError, check_pose_diversity};
use crate::model::{Frame, JointVector, PandaModel};
use crate::vision::camera::CameraModel;

/// Constraints of [`plan_calibration_poses`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosePlanOptions {
    /// Distance (rad) every joint keeps from its limits.
    pub joint_margin_rad: f64,
    /// Lowest flange height above the base plane (m).
    pub min_flange_height_m: f64,
    /// Lowest height of any board point (m).
    pub min_board_height_m: f64,
    /// Smallest horizontal distance of the flange from the base's z axis (m).
    pub min_radius_m: f64,
    /// Largest angle (deg) between the board normal and the direction to the camera.
    pub max_tilt_deg: f64,
    /// Margin (px) the board keeps from the image border.
    pub margin_px: f64,
    /// Smallest size of one square in the image (px).
    pub min_square_px: f64,
    /// Random joint vectors tried at most.
    pub max_samples: usize,
    /// Qualifying candidates collected per requested pose before picking.
    pub candidates_per_pose: usize,
}

impl Default for PosePlanOptions {
    fn default() -> Self {
        PosePlanOptions {
            joint_margin_rad: 0.15,
            min_flange_height_m: 0.15,
            min_board_height_m: 0.05,
            min_radius_m: 0.3,
            max_tilt_deg: 45.0,
            margin_px: 12.0,
            min_square_px: 12.0,
            max_samples: 4_000_000,
            candidates_per_pose: 40,
        }
    }
}

/// Why no pose set could be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PosePlanError {
    /// Fewer qualifying poses than requested.
    #[error(
        "camera `{camera}`: only {found} of {wanted} arm poses show the board inside the image \
         after {samples} random joint vectors; the camera may not see the arm's workspace, \
         or the board is too large or too small for it (try another --board/--square)"
    )]
    NotEnoughPoses {
        /// Camera name.
        camera: String,
        /// Qualifying poses found.
        found: usize,
        /// Poses wanted.
        wanted: usize,
        /// Samples tried.
        samples: usize,
    },
    /// The picked set is degenerate (cannot happen with varied candidates, but checked).
    #[error("camera `{camera}`: the planned poses are degenerate: {source}")]
    Degenerate {
        /// Camera name.
        camera: String,
        /// Why.
        source: HandEyeError,
    },
}

/// The board seen by the camera: what [`plan_calibration_poses`] checks.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardGeometry {
    /// Points that must be in the image (board frame, m): inner corners and outline.
    pub points: Vec<Vector3<f64>>,
    /// Centre of the board (board frame, m).
    pub centre: Vector3<f64>,
    /// Normal of the printed side (board frame, unit).
    pub normal: Vector3<f64>,
    /// Side of one square (m).
    pub square_m: f64,
}

impl BoardGeometry {
    /// The inner corners and the outer outline (margin included) of a checkerboard, whose
    /// printed side faces its `+z` (see [`Checkerboard`]).
    pub fn of_checkerboard(board: &Checkerboard) -> Self {
        let ([x0, y0], [x1, y1]) = board.outer_extent();
        let mut points = board.corners_3d();
        points
            .extend([[x0, y0], [x1, y0], [x0, y1], [x1, y1]].map(|[x, y]| Vector3::new(x, y, 0.0)));
        let c = board.centre_xy();
        BoardGeometry {
            points,
            centre: Vector3::new(c.x, c.y, 0.0),
            normal: Vector3::z(),
            square_m: board.square_m(),
        }
    }
}

/// Whether the board at joint vector `q` qualifies (see the module doc).
pub fn pose_qualifies(
    model: &PandaModel,
    camera: &CameraModel,
    board: &BoardGeometry,
    flange_board: &Isometry3<f64>,
    q: &JointVector,
    options: &PosePlanOptions,
) -> bool {
    let limits = model.limits();
    let margin = options.joint_margin_rad;
    if (0..q.len()).any(|j| q[j] < limits.q_min[j] + margin || q[j] > limits.q_max[j] - margin) {
        return false;
    }
    let flange = model.pose(q, Frame::Flange);
    let f = flange.translation.vector;
    if f.z < options.min_flange_height_m || f.xy().norm() < options.min_radius_m {
        return false;
    }
    let base_board = flange * flange_board;
    let centre = base_board * Point3::from(board.centre);
    let to_camera = camera.position - centre.coords;
    let distance = to_camera.norm();
    let normal = base_board.rotation * board.normal;
    if normal.dot(&to_camera) < distance * options.max_tilt_deg.to_radians().cos() {
        return false;
    }
    if camera.intrinsics.fx.min(camera.intrinsics.fy) * board.square_m / distance
        < options.min_square_px
    {
        return false;
    }
    let m = options.margin_px;
    board.points.iter().all(|p| {
        let p = base_board * Point3::from(*p);
        p.z >= options.min_board_height_m
            && camera.project(&p.coords).is_some_and(|uv| {
                uv.x >= m
                    && uv.y >= m
                    && uv.x <= f64::from(camera.intrinsics.width) - m
                    && uv.y <= f64::from(camera.intrinsics.height) - m
            })
    })
}

/// Picks `count` varied arm poses that show the board to `camera` (see the module doc).
pub fn plan_calibration_poses(
    model: &PandaModel,
    camera: &CameraModel,
    board: &BoardGeometry,
    flange_board: &Isometry3<f64>,
    count: usize,
    seed: u64,
    options: &PosePlanOptions,
) -> Result<Vec<JointVector>, PosePlanError> {
    let mut rng = SmallRng::seed_from_u64(seed);
    let limits = model.limits();
    let wanted_candidates = count.saturating_mul(options.candidates_per_pose).max(count);
    let mut candidates: Vec<(JointVector, Isometry3<f64>)> = Vec::new();
    let mut samples = 0;
    while samples < options.max_samples && candidates.len() < wanted_candidates {
        samples += 1;
        let q = JointVector::from_fn(|j, _| rng.random_range(limits.q_min[j]..limits.q_max[j]));
        if pose_qualifies(model, camera, board, flange_board, &q, options) {
            candidates.push((q, model.pose(&q, Frame::Flange) * flange_board));
        }
    }
    if candidates.len() < count {
        return Err(PosePlanError::NotEnoughPoses {
            camera: camera.name.clone(),
            found: candidates.len(),
            wanted: count,
            samples,
        });
    }
    // Farthest-point sampling on the board orientation.
    let mut picked = vec![0usize];
    let mut nearest: Vec<f64> = candidates
        .iter()
        .map(|c| c.1.rotation.angle_to(&candidates[0].1.rotation))
        .collect();
    while picked.len() < count {
        let (next, _) = nearest
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap_or((0, &0.0));
        picked.push(next);
        for (d, c) in nearest.iter_mut().zip(&candidates) {
            *d = d.min(c.1.rotation.angle_to(&candidates[next].1.rotation));
        }
    }
    let poses: Vec<JointVector> = picked.iter().map(|&i| candidates[i].0).collect();
    let flanges: Vec<_> = poses.iter().map(|q| model.pose(q, Frame::Flange)).collect();
    check_pose_diversity(&flanges).map_err(|source| PosePlanError::Degenerate {
        camera: camera.name.clone(),
        source,
    })?;
    Ok(poses)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::config::embedded_sim_vision;
    use nalgebra::{Translation3, UnitQuaternion};

    fn board() -> BoardGeometry {
        BoardGeometry::of_checkerboard(&Checkerboard::default())
    }

    fn mount(b: &BoardGeometry) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(Vector3::new(-b.centre.x, -b.centre.y, 0.01)),
            UnitQuaternion::identity(),
        )
    }

    #[test]
    fn plans_varied_poses_that_see_the_board_for_both_sim_cameras() {
        let config = embedded_sim_vision();
        let model = PandaModel::embedded().expect("model");
        let b = board();
        let x = mount(&b);
        let options = PosePlanOptions::default();
        for cam in &config.cameras {
            let camera = CameraModel::from_config(cam).expect("camera");
            let poses = plan_calibration_poses(&model, &camera, &b, &x, 12, 7, &options)
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(poses.len(), 12);
            for q in &poses {
                assert!(pose_qualifies(&model, &camera, &b, &x, q, &options));
            }
            let flanges: Vec<_> = poses.iter().map(|q| model.pose(q, Frame::Flange)).collect();
            let spread = check_pose_diversity(&flanges).expect("varied");
            assert!(spread > 30.0, "camera {}: spread {spread}", cam.name);
            // Same seed, same poses.
            let again =
                plan_calibration_poses(&model, &camera, &b, &x, 12, 7, &options).expect("plan");
            assert_eq!(poses, again);
        }
    }

    #[test]
    fn a_camera_that_sees_nothing_reachable_is_reported() {
        let mut config = embedded_sim_vision();
        let cam = &mut config.cameras[0];
        cam.position = [5.0, 5.0, 5.0];
        let camera = CameraModel::from_config(cam).expect("camera");
        let model = PandaModel::embedded().expect("model");
        let b = board();
        let options = PosePlanOptions {
            max_samples: 20_000,
            ..PosePlanOptions::default()
        };
        let e =
            plan_calibration_poses(&model, &camera, &b, &mount(&b), 5, 1, &options).unwrap_err();
        assert!(
            matches!(e, PosePlanError::NotEnoughPoses { found: 0, .. }),
            "{e}"
        );
    }
}
