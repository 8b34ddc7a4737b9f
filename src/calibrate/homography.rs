//! Plane-to-image homography by the normalized direct linear transform (DLT).
//!
//! A plane point `M = (X, Y)` and its image `m = (u, v)` satisfy `s·m̃ = H·M̃` (Zhang 2000,
//! eq. 2, with `H = A·[r1 r2 t]`). Each correspondence gives two rows of `A·h = 0`
//! (`h` = the 9 entries of `H`, row-major):
//!
//! ```text
//! [ −X  −Y  −1   0   0   0   uX  uY  u ]
//! [  0   0   0  −X  −Y  −1   vX  vY  v ]
//! ```
//!
//! `h` is the right singular vector of `A` with the smallest singular value. Both point
//! sets are first normalized (Hartley 1997, "In defense of the eight-point algorithm",
//! IEEE TPAMI 19(6)): translated to their centroid and scaled to a mean distance of √2,
//! `H = T_m⁻¹·Ĥ·T_M`; without it the system is badly conditioned in pixels.

use nalgebra::{DMatrix, Matrix3, Vector2, Vector3};

/// Why a homography could not be estimated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum HomographyError {
    /// Fewer than 4 correspondences, or the two lists differ in length.
    #[error(
        "homography: need at least 4 point pairs of equal count, got {plane} plane and {image} image points"
    )]
    TooFewPoints {
        /// Plane points given.
        plane: usize,
        /// Image points given.
        image: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("homography: point {index} is not finite")]
    NonFinite {
        /// Index of the pair.
        index: usize,
    },
    /// The points are (nearly) collinear or coincide, so `H` is not determined.
    #[error(
        "homography: the points are degenerate (collinear or coincident); use points spread over the plane"
    )]
    Degenerate,
}

/// `T` (3×3) moving `points` to their centroid and scaling them to a mean distance √2.
fn normalizing_transform(points: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let mean = points.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    if !(mean.is_finite() && mean > 1e-300) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean;
    Some(Matrix3::new(
        s,
        0.0,
        -s * c.x,
        0.0,
        s,
        -s * c.y,
        0.0,
        0.0,
        1.0,
    ))
}

/// Applies `H` to a plane point: `m = π(H·(X, Y, 1))`; `None` at infinity.
pub fn apply_homography(h: &Matrix3<f64>, p: &Vector2<f64>) -> Option<Vector2<f64>> {
    let q = h * Vector3::new(p.x, p.y, 1.0);
    (q.z.abs() > 1e-300).then(|| Vector2::new(q.x / q.z, q.y / q.z))
}

/// The homography `H` (scaled so that `‖H‖_F = 1` and `H₃₃ ≥ 0`) mapping `plane` points to
/// `image` points.
pub fn homography(
    plane: &[Vector2<f64>],
    image: &[Vector2<f64>],
) -> Result<Matrix3<f64>, HomographyError> {
    if plane.len() != image.len() || plane.len() < 4 {
        return Err(HomographyError::TooFewPoints {
            plane: plane.len(),
            image: image.len(),
        });
    }
    for (i, (a, b)) in plane.iter().zip(image).enumerate() {
        if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
            return Err(HomographyError::NonFinite { index: i });
        }
    }
    let tm = normalizing_transform(plane).ok_or(HomographyError::Degenerate)?;
    let ti = normalizing_transform(image).ok_or(HomographyError::Degenerate)?;
    let n = plane.len();
    // At least 9 rows so that the SVD yields all 9 right singular vectors.
    let mut a = DMatrix::<f64>::zeros((2 * n).max(9), 9);
    for (k, (p, q)) in plane.iter().zip(image).enumerate() {
        let pn = tm * Vector3::new(p.x, p.y, 1.0);
        let qn = ti * Vector3::new(q.x, q.y, 1.0);
        let (x, y, u, v) = (pn.x, pn.y, qn.x, qn.y);
        let r0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for c in 0..9 {
            a[(2 * k, c)] = r0[c];
            a[(2 * k + 1, c)] = r1[c];
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t.ok_or(HomographyError::Degenerate)?;
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]));
    let (smallest, second) = (order[0], order[1]);
    // A unique solution needs a one-dimensional null space.
    if svd.singular_values[second] < 1e-9 * svd.singular_values[order[8]] {
        return Err(HomographyError::Degenerate);
    }
    let h = v_t.row(smallest);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let ti_inv = ti.try_inverse().ok_or(HomographyError::Degenerate)?;
    let mut hm = ti_inv * hn * tm;
    let norm = hm.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return Err(HomographyError::Degenerate);
    }
    hm /= norm;
    if hm[(2, 2)] < 0.0 {
        hm = -hm;
    }
    if hm.determinant().abs() < 1e-15 {
        return Err(HomographyError::Degenerate);
    }
    Ok(hm)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Vec<Vector2<f64>> {
        (0..6)
            .flat_map(|j| (0..8).map(move |i| Vector2::new(i as f64 * 0.0245, j as f64 * 0.0245)))
            .collect()
    }

    #[test]
    fn recovers_an_exact_homography() {
        let truth = Matrix3::new(520.0, 40.0, 300.0, -25.0, 480.0, 210.0, 0.3, -0.2, 1.0);
        let plane = grid();
        let image: Vec<_> = plane
            .iter()
            .map(|p| apply_homography(&truth, p).expect("finite"))
            .collect();
        let h = homography(&plane, &image).expect("estimates");
        let scaled = truth / truth.norm();
        assert!((h - scaled).norm() < 1e-10, "{h} vs {scaled}");
        for (p, q) in plane.iter().zip(&image) {
            let m = apply_homography(&h, p).expect("finite");
            assert!((m - q).norm() < 1e-8);
        }
    }

    #[test]
    fn four_points_are_enough() {
        let plane = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(1.0, 1.0),
            Vector2::new(0.0, 1.0),
        ];
        let image = vec![
            Vector2::new(10.0, 20.0),
            Vector2::new(110.0, 25.0),
            Vector2::new(120.0, 140.0),
            Vector2::new(5.0, 130.0),
        ];
        let h = homography(&plane, &image).expect("estimates");
        for (p, q) in plane.iter().zip(&image) {
            assert!((apply_homography(&h, p).expect("finite") - q).norm() < 1e-9);
        }
    }

    #[test]
    fn refuses_degenerate_input() {
        let line: Vec<_> = (0..10)
            .map(|i| Vector2::new(i as f64, 2.0 * i as f64))
            .collect();
        let image: Vec<_> = (0..10).map(|i| Vector2::new(i as f64, 5.0)).collect();
        assert_eq!(homography(&line, &image), Err(HomographyError::Degenerate));
        assert!(matches!(
            homography(&line[..3], &image[..3]),
            Err(HomographyError::TooFewPoints { .. })
        ));
        let mut bad = grid();
        bad[3].x = f64::NAN;
        let image = grid();
        assert_eq!(
            homography(&bad, &image),
            Err(HomographyError::NonFinite { index: 3 })
        );
    }
}
