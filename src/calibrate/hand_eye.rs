//! Closed-form robot-world / hand-eye calibration `A_i X = Z B_i` (eye-to-hand).
//!
//! A camera is fixed in the robot's world (unknown `Z = T_base_cam`), a calibration board
//! is rigidly mounted on the flange (unknown `X = T_flange_board`). At arm pose `i` the
//! flange pose `A_i = T_base_flange_i` is known from the joint angles and the board pose in
//! the camera `B_i = T_cam_board_i` is measured from the image. Both paths from the board to
//! the base must agree:
//!
//! ```text
//! A_i X = Z B_i          R_Ai R_X = R_Z R_Bi,     R_Ai t_X + t_Ai = R_Z t_Bi + t_Z
//! ```
//!
//! **Rotations** (Shah 2013, "Solving the robot-world/hand-eye calibration problem using the
//! Kronecker product", J. Mechanisms Robotics 5(3), eqs. 9–14): with the column-major
//! `vec(M N P) = (Pᵀ ⊗ M) vec(N)`, every pose gives nine linear equations
//!
//! ```text
//! [ I₃ ⊗ R_Ai   −(R_Biᵀ ⊗ I₃) ] [vec R_X; vec R_Z] = 0          (9 × 18)
//! ```
//!
//! The stacked system's right singular vector of the smallest singular value is
//! `[vec R_X; vec R_Z]` up to a common scale `α`, fixed by `det(α R_X) = 1`; each block is
//! then projected onto SO(3) (nearest rotation in the Frobenius norm, `U diag(1,1,det) Vᵀ`).
//!
//! **Translations** (Shah 2013, eq. 15): linear least squares in `[t_X; t_Z]` (6 unknowns)
//! of `[R_Ai  −I₃] [t_X; t_Z] = R_Z t_Bi − t_Ai` stacked over all poses.
//!
//! **Degenerate pose sets.** `X` and `Z` are unique only when the relative flange motions
//! `A_iᵀA_j` rotate about at least two non-parallel axes (Tsai & Lenz 1989, §III; Shah 2013,
//! §3). [`check_pose_diversity`] measures the spread of those axes: with `S = Σ a aᵀ` over
//! the unit axes `a` of the relative rotations larger than [`MIN_RELATIVE_ROTATION_DEG`] and
//! `λ₁ ≥ λ₂` its eigenvalues, the axes span an effective angle `φ = 2·atan(√(λ₂/λ₁))` (two
//! equal groups of axes `φ` apart give exactly `φ`). Below [`MIN_AXIS_SPREAD_DEG`] the problem
//! is refused with [`HandEyeError::ParallelRotationAxes`].

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3,
};

/// Relative flange rotations smaller than this (deg) carry no axis information and are
/// ignored by the diversity check.
pub const MIN_RELATIVE_ROTATION_DEG: f64 = 10.0;

/// Smallest accepted effective spread (deg) of the relative rotation axes.
pub const MIN_AXIS_SPREAD_DEG: f64 = 15.0;

/// Fewest poses the closed-form solution accepts (two relative motions).
pub const MIN_POSES: usize = 3;

/// Why `A_i X = Z B_i` could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum HandEyeError {
    /// Too few arm poses.
    #[error(
        "{got} usable arm poses; eye-to-hand calibration needs at least {need} \
         (10–20 are better): record more poses with the board in view"
    )]
    TooFewPoses {
        /// Poses given.
        got: usize,
        /// Poses needed.
        need: usize,
    },
    /// The two pose lists differ in length.
    #[error("{flange} flange poses but {board} board poses; give one of each per image")]
    LengthMismatch {
        /// Flange poses.
        flange: usize,
        /// Board poses.
        board: usize,
    },
    /// A pose holds NaN or infinity.
    #[error(
        "pose {index} is not finite; check the joint angles and the board detection of that image"
    )]
    NonFinite {
        /// Index of the pose.
        index: usize,
    },
    /// No two flange orientations differ enough.
    #[error(
        "the flange orientations of all poses differ by less than {min_deg}°: the arm was only \
         translated. Between poses, also turn the flange by 20–40° about different axes \
         (e.g. joints 5, 6 and 7), keeping the board in view"
    )]
    NoRotation {
        /// Threshold (deg).
        min_deg: f64,
    },
    /// The relative rotations turn about (nearly) one axis.
    #[error(
        "the arm poses rotate the flange about nearly one axis (axis spread {spread_deg:.1}°, \
         need at least {min_deg}°), so the camera pose is not determined: choose poses that \
         also tilt the board about a second and third axis (e.g. turn joint 7 and tilt \
         joints 5 and 6 between poses, by 20–40°), keeping the board in view"
    )]
    ParallelRotationAxes {
        /// Measured effective spread (deg).
        spread_deg: f64,
        /// Required spread (deg).
        min_deg: f64,
    },
    /// A linear solve failed (cannot happen after the diversity check unless the data is
    /// wildly inconsistent).
    #[error(
        "the linear {what} system of the eye-to-hand calibration is singular; the board poses do not match the arm poses"
    )]
    Singular {
        /// Which system.
        what: &'static str,
    },
}

/// The result of the closed-form solution.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEyeSolution {
    /// `X = T_flange_board`.
    pub flange_board: Isometry3<f64>,
    /// `Z = T_base_cam`.
    pub base_camera: Isometry3<f64>,
    /// Effective spread of the relative rotation axes (deg), see the module doc.
    pub axis_spread_deg: f64,
}

/// The effective spread (deg) of the relative flange rotation axes, or the error that
/// says how to choose better poses.
pub fn check_pose_diversity(flange: &[Isometry3<f64>]) -> Result<f64, HandEyeError> {
    if flange.len() < MIN_POSES {
        return Err(HandEyeError::TooFewPoses {
            got: flange.len(),
            need: MIN_POSES,
        });
    }
    let min_angle = MIN_RELATIVE_ROTATION_DEG.to_radians();
    let mut axes = Vec::new();
    for (i, a) in flange.iter().enumerate() {
        for b in &flange[i + 1..] {
            let relative = a.rotation.inverse() * b.rotation;
            if let Some((axis, angle)) = relative.axis_angle()
                && angle >= min_angle
            {
                axes.push(axis.into_inner());
            }
        }
    }
    let Some(spread_deg) = axis_spread_deg(&axes) else {
        return Err(HandEyeError::NoRotation {
            min_deg: MIN_RELATIVE_ROTATION_DEG,
        });
    };
    if spread_deg < MIN_AXIS_SPREAD_DEG {
        return Err(HandEyeError::ParallelRotationAxes {
            spread_deg,
            min_deg: MIN_AXIS_SPREAD_DEG,
        });
    }
    Ok(spread_deg)
}

/// Effective spread `2·atan(√(λ₂/λ₁))` (deg) of unit axes (lines: `a` and `−a` are the
/// same), from the eigenvalues of `Σ a aᵀ`; `None` without axes.
pub fn axis_spread_deg(axes: &[Vector3<f64>]) -> Option<f64> {
    if axes.is_empty() {
        return None;
    }
    let scatter = axes
        .iter()
        .fold(Matrix3::<f64>::zeros(), |s, a| s + a * a.transpose());
    let mut eig = scatter.symmetric_eigenvalues().as_slice().to_vec();
    eig.sort_by(|x, y| y.total_cmp(x));
    Some(2.0 * (eig[1].max(0.0) / eig[0]).sqrt().atan().to_degrees())
}

/// Nearest rotation (Frobenius norm) to `m`.
fn nearest_rotation(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    Some(Rotation3::from_matrix_unchecked(r))
}

/// Solves `A_i X = Z B_i` in closed form (Shah 2013), after [`check_pose_diversity`].
///
/// `flange[i] = A_i = T_base_flange_i`, `board[i] = B_i = T_cam_board_i`.
pub fn solve_ax_zb(
    flange: &[Isometry3<f64>],
    board: &[Isometry3<f64>],
) -> Result<HandEyeSolution, HandEyeError> {
    if flange.len() != board.len() {
        return Err(HandEyeError::LengthMismatch {
            flange: flange.len(),
            board: board.len(),
        });
    }
    for (index, (a, b)) in flange.iter().zip(board).enumerate() {
        let finite = |t: &Isometry3<f64>| {
            t.translation.vector.iter().all(|v| v.is_finite())
                && t.rotation.coords.iter().all(|v| v.is_finite())
        };
        if !(finite(a) && finite(b)) {
            return Err(HandEyeError::NonFinite { index });
        }
    }
    let axis_spread_deg = check_pose_diversity(flange)?;
    let n = flange.len();

    // Rotations: the null vector of the stacked Kronecker system.
    let eye3 = Matrix3::<f64>::identity();
    let mut k = DMatrix::<f64>::zeros(9 * n, 18);
    for (i, (a, b)) in flange.iter().zip(board).enumerate() {
        let ra = a.rotation.to_rotation_matrix().into_inner();
        let rb = b.rotation.to_rotation_matrix().into_inner();
        let left = eye3.kronecker(&ra);
        let right = -rb.transpose().kronecker(&eye3);
        k.view_mut((9 * i, 0), (9, 9)).copy_from(&left);
        k.view_mut((9 * i, 9), (9, 9)).copy_from(&right);
    }
    // The 18×18 normal matrix has the same null vector; its symmetric eigen-decomposition
    // is cheaper than the SVD of the tall 9n × 18 system and accurate enough for an
    // initial value that the reprojection refinement then polishes.
    let normal = k.transpose() * &k;
    let eig = normal.symmetric_eigen();
    let (smallest, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))
        .ok_or(HandEyeError::Singular { what: "rotation" })?;
    let v = eig.eigenvectors.column(smallest);
    let rx_raw = Matrix3::from_column_slice(&v.as_slice()[0..9]);
    let rz_raw = Matrix3::from_column_slice(&v.as_slice()[9..18]);
    let det = rx_raw.determinant();
    if !(det.is_finite() && det.abs() > 1e-12) {
        return Err(HandEyeError::Singular { what: "rotation" });
    }
    let alpha = det.signum() / det.abs().cbrt();
    let rx =
        nearest_rotation(&(rx_raw * alpha)).ok_or(HandEyeError::Singular { what: "rotation" })?;
    let rz =
        nearest_rotation(&(rz_raw * alpha)).ok_or(HandEyeError::Singular { what: "rotation" })?;

    // Translations: [R_Ai  −I] [t_X; t_Z] = R_Z t_Bi − t_Ai.
    let mut c = DMatrix::<f64>::zeros(3 * n, 6);
    let mut d = DVector::<f64>::zeros(3 * n);
    for (i, (a, b)) in flange.iter().zip(board).enumerate() {
        let ra = a.rotation.to_rotation_matrix().into_inner();
        c.view_mut((3 * i, 0), (3, 3)).copy_from(&ra);
        c.view_mut((3 * i, 3), (3, 3)).copy_from(&(-eye3));
        let rhs = rz * b.translation.vector - a.translation.vector;
        d.rows_mut(3 * i, 3).copy_from(&rhs);
    }
    let t = c
        .svd(true, true)
        .solve(&d, 1e-12)
        .map_err(|_| HandEyeError::Singular {
            what: "translation",
        })?;
    let tx = Vector3::new(t[0], t[1], t[2]);
    let tz = Vector3::new(t[3], t[4], t[5]);
    Ok(HandEyeSolution {
        flange_board: Isometry3::from_parts(
            Translation3::from(tx),
            UnitQuaternion::from_rotation_matrix(&rx),
        ),
        base_camera: Isometry3::from_parts(
            Translation3::from(tz),
            UnitQuaternion::from_rotation_matrix(&rz),
        ),
        axis_spread_deg,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::SmallRng;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    fn pose(rx: f64, ry: f64, rz: f64, t: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_euler_angles(rx, ry, rz),
        )
    }

    fn truth() -> (Isometry3<f64>, Isometry3<f64>) {
        let x = pose(0.1, -0.05, 0.3, [0.01, -0.02, 0.04]);
        let z = pose(3.0, 0.1, -1.2, [0.64, 0.375, 1.065]);
        (x, z)
    }

    /// Random flange poses rotating about every axis and the board poses they imply.
    fn poses(
        n: usize,
        seed: u64,
        noise: Option<(f64, f64)>,
    ) -> (Vec<Isometry3<f64>>, Vec<Isometry3<f64>>) {
        let (x, z) = truth();
        let mut rng = SmallRng::seed_from_u64(seed);
        let mut a = Vec::new();
        let mut b = Vec::new();
        for _ in 0..n {
            let ai = pose(
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.6..0.6),
                rng.random_range(-1.5..1.5),
                [
                    rng.random_range(0.3..0.7),
                    rng.random_range(-0.2..0.2),
                    rng.random_range(0.2..0.5),
                ],
            );
            let mut bi = z.inverse() * ai * x;
            if let Some((rot_std, trans_std)) = noise {
                let nr = Normal::new(0.0, rot_std).expect("std > 0");
                let nt = Normal::new(0.0, trans_std).expect("std > 0");
                let dr =
                    UnitQuaternion::from_scaled_axis(Vector3::from_fn(|_, _| nr.sample(&mut rng)));
                let dt = Vector3::from_fn(|_, _| nt.sample(&mut rng));
                bi = Isometry3::from_parts(
                    Translation3::from(bi.translation.vector + dt),
                    dr * bi.rotation,
                );
            }
            a.push(ai);
            b.push(bi);
        }
        (a, b)
    }

    fn errors(s: &HandEyeSolution) -> (f64, f64, f64, f64) {
        let (x, z) = truth();
        (
            (s.base_camera.translation.vector - z.translation.vector).norm(),
            s.base_camera.rotation.angle_to(&z.rotation).to_degrees(),
            (s.flange_board.translation.vector - x.translation.vector).norm(),
            s.flange_board.rotation.angle_to(&x.rotation).to_degrees(),
        )
    }

    #[test]
    fn exact_poses_give_the_exact_transforms() {
        let (a, b) = poses(8, 1, None);
        let s = solve_ax_zb(&a, &b).expect("well-posed");
        let (tz, rz, tx, rx) = errors(&s);
        assert!(
            tz < 1e-9 && rz < 1e-7 && tx < 1e-9 && rx < 1e-7,
            "{tz} {rz} {tx} {rx}"
        );
        assert!(s.axis_spread_deg > 45.0, "{}", s.axis_spread_deg);
    }

    #[test]
    fn noisy_poses_give_close_transforms() {
        // 0.2° and 1 mm noise on each measured board pose, as a single-view pose gives.
        let (a, b) = poses(15, 2, Some((0.2f64.to_radians(), 0.001)));
        let s = solve_ax_zb(&a, &b).expect("well-posed");
        let (tz, rz, tx, rx) = errors(&s);
        assert!(
            tz < 0.005 && rz < 0.3 && tx < 0.005 && rx < 0.3,
            "{tz} {rz} {tx} {rx}"
        );
        // Not exact either.
        assert!(tz > 1e-6);
    }

    #[test]
    fn rotations_about_one_axis_are_refused() {
        let (x, z) = truth();
        let a: Vec<_> = (0..8)
            .map(|i| {
                pose(
                    0.0,
                    0.0,
                    0.3 * f64::from(i),
                    [0.4 + 0.02 * f64::from(i), 0.0, 0.3],
                )
            })
            .collect();
        let b: Vec<_> = a.iter().map(|ai| z.inverse() * ai * x).collect();
        match solve_ax_zb(&a, &b) {
            Err(HandEyeError::ParallelRotationAxes { spread_deg, .. }) => assert!(spread_deg < 1.0),
            other => panic!("expected ParallelRotationAxes, got {other:?}"),
        }
        let msg = check_pose_diversity(&a).unwrap_err().to_string();
        assert!(msg.contains("joint 7"), "{msg}");
    }

    #[test]
    fn pure_translations_and_too_few_poses_are_refused() {
        let a: Vec<_> = (0..5)
            .map(|i| pose(0.1, 0.2, 0.3, [0.4 + 0.05 * f64::from(i), 0.0, 0.3]))
            .collect();
        assert!(matches!(
            check_pose_diversity(&a),
            Err(HandEyeError::NoRotation { .. })
        ));
        let (a, b) = poses(2, 3, None);
        assert!(matches!(
            solve_ax_zb(&a, &b),
            Err(HandEyeError::TooFewPoses { got: 2, need: 3 })
        ));
        let (a, b) = poses(4, 3, None);
        assert!(matches!(
            solve_ax_zb(&a, &b[..3]),
            Err(HandEyeError::LengthMismatch { .. })
        ));
        let mut b = b;
        b[1].translation.vector.x = f64::NAN;
        assert!(matches!(
            solve_ax_zb(&a, &b),
            Err(HandEyeError::NonFinite { index: 1 })
        ));
    }

    #[test]
    fn spread_of_two_axis_groups_is_their_angle() {
        let tilted = Vector3::new(30f64.to_radians().cos(), 30f64.to_radians().sin(), 0.0);
        let axes = [Vector3::x(), -Vector3::x(), tilted, tilted];
        let spread = axis_spread_deg(&axes).expect("axes");
        assert!((spread - 30.0).abs() < 1e-9, "{spread}");
        assert!(axis_spread_deg(&[Vector3::z(); 3]).expect("axes") < 1e-6);
        assert_eq!(axis_spread_deg(&[]), None);
    }
}
