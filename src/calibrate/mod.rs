//! Camera calibration with a checkerboard (SPEC §2; paper B §5.7: Zhang's method with a
//! 9 × 7-square board of 24.5 mm).
//!
//! - [`board`]: the checkerboard, its frame and colours (sizes count inner corners).
//! - [`board_render`]: renders a board at a pose through a [`CameraModel`](crate::vision::CameraModel),
//!   with its distortion, anti-aliasing, blur and seeded noise (sim ground truth).
//! - [`corners`]: inner-corner detection, ordering and sub-pixel refinement.
//! - [`homography`]: the normalized DLT plane → image homography.
//! - [`least_squares`]: Levenberg–Marquardt and the 6-vector pose parametrization.
//! - [`zhang`]: Zhang's closed form, the full refinement of intrinsics and distortion, and
//!   the single-view pose of a board in a calibrated camera ([`zhang::board_pose`]).
//! - [`extrinsics`]: eye-to-hand calibration of a fixed camera (board on the flange),
//!   closed form of [`hand_eye`] refined on the reprojection error; [`poses_file`] reads the
//!   arm poses (`POSES.csv`), [`pose_plan`] picks poses for sim data sets.
//! - [`record`]: recording a data set shot by shot (fresh frames, the joint angles at each
//!   frame's capture time, a folder that stays valid after every shot).

pub mod board;
pub mod board_render;
pub mod corners;
pub mod extrinsics;
pub mod hand_eye;
pub mod homography;
pub mod least_squares;
pub mod pose_plan;
pub mod poses_file;
pub mod record;
pub mod zhang;

pub use board::{BoardError, Checkerboard};
pub use board_render::{BoardRenderOptions, BoardRenderer, project_board_corners, render_board};
pub use corners::{
    BoardCorners, CornerError, CornerOptions, GrayImage, find_board_corners,
    find_board_corners_in_file,
};
pub use homography::{HomographyError, homography};
pub use least_squares::{
    LeastSquaresError, LeastSquaresOptions, LeastSquaresSolution, ResidualModel, minimize,
};
pub use zhang::{
    Calibration, CalibrationError, CalibrationOptions, Intrinsics, PlanarPose, PlanarView,
    board_pose, calibrate, planar_pose,
};
