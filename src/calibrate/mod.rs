//! Camera calibration: intrinsics (Zhang's method on a checkerboard) and the eye-to-hand
//! extrinsics of a fixed camera (paper B §5.7; SPEC §2).

pub mod extrinsics;
pub mod hand_eye;
pub mod pose_plan;
pub mod poses_file;
