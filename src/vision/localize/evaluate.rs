//! Round-trip evaluation of localization: project known base-frame points through both
//! cameras, box them (optionally with uniform ±`noise_px` on every box edge), localize,
//! and compare with the truth.
//!
//! Errors in metres (base frame); depth error is the error along the top camera's
//! optical axis relative to the depth (%), as in paper A's Table 1.

use nalgebra::Vector3;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use super::Localizer;
use crate::vision::bbox::BoundingBox;
use crate::vision::camera::CameraModel;
use crate::vision::config::LocalizationMethod;

/// Error statistics of one method over a point set.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorStats {
    /// Localizations attempted.
    pub attempts: usize,
    /// Localizations that returned an error.
    pub failures: usize,
    /// Mean Euclidean error (m).
    pub mean_m: f64,
    /// RMS Euclidean error (m).
    pub rms_m: f64,
    /// Largest Euclidean error (m).
    pub max_m: f64,
    /// Largest absolute error per base axis (m).
    pub max_axis_m: [f64; 3],
    /// Largest depth error relative to the depth along the top camera's axis (%).
    pub max_depth_pct: f64,
}

/// Paper A's Table 1 "measured" positions, in the paper's top-camera frame (cm).
pub const PAPER_TABLE1_CM: [[f64; 3]; 6] = [
    [-9.5, 23.2, 93.3],
    [7.5, 32.1, 93.5],
    [0.0, 24.1, 93.5],
    [0.8, 29.8, 74.4],
    [-9.0, 1.9, 74.4],
    [8.5, 1.2, 74.6],
];

/// Paper A's Table 1 positions in the base frame (m), through the top camera's pose:
/// `P = R_top·diag(−1, −1, 1)·P_O^C + P_C^M` (see [`super::paper`]).
pub fn paper_table1_points(top: &CameraModel) -> Vec<Vector3<f64>> {
    PAPER_TABLE1_CM
        .iter()
        .map(|p| top.to_base(&(Vector3::new(-p[0], -p[1], p[2]) / 100.0)))
        .collect()
}

/// Points of a regular grid (spacing `step`, m) in the box `[lo, hi]` (base frame) that
/// both cameras see at least `margin_px` inside their images.
pub fn visible_grid(
    cameras: [&CameraModel; 2],
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    step: f64,
    margin_px: f64,
) -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    if step.is_nan() || step <= 0.0 {
        return out;
    }
    let n = |a: f64, b: f64| ((b - a) / step).floor() as usize + 1;
    for i in 0..n(lo.x, hi.x) {
        for j in 0..n(lo.y, hi.y) {
            for k in 0..n(lo.z, hi.z) {
                let p = lo + Vector3::new(i as f64, j as f64, k as f64) * step;
                let seen = cameras.iter().all(|c| {
                    c.project(&p).is_some_and(|uv| {
                        uv.x >= margin_px
                            && uv.y >= margin_px
                            && uv.x <= f64::from(c.intrinsics.width) - margin_px
                            && uv.y <= f64::from(c.intrinsics.height) - margin_px
                    })
                });
                if seen {
                    out.push(p);
                }
            }
        }
    }
    out
}

/// A box of `size_px` centred on the projection of `p`, each edge moved by a uniform
/// draw in `[−noise_px, noise_px]`.
fn noisy_box(
    camera: &CameraModel,
    p: &Vector3<f64>,
    size_px: f64,
    noise_px: f64,
    rng: &mut SmallRng,
) -> Option<BoundingBox> {
    // A draw needs a finite range (rand panics otherwise): a noise no box survives is a
    // failed attempt, not a crash.
    if !(noise_px.is_finite() && noise_px.abs() < 1e12) {
        return None;
    }
    let noise_px = noise_px.abs();
    let uv = camera.project(p)?;
    let b = BoundingBox::from_centre(uv.x, uv.y, size_px, size_px);
    let mut jitter = || {
        if noise_px > 0.0 {
            rng.random_range(-noise_px..=noise_px)
        } else {
            0.0
        }
    };
    Some(BoundingBox::new(
        b.xmin + jitter(),
        b.ymin + jitter(),
        b.xmax + jitter(),
        b.ymax + jitter(),
    ))
}

/// Localizes every point `trials` times with fresh noise and collects the errors.
pub fn evaluate(
    localizer: &Localizer,
    method: LocalizationMethod,
    points: &[Vector3<f64>],
    noise_px: f64,
    trials: usize,
    seed: u64,
) -> ErrorStats {
    let mut rng = SmallRng::seed_from_u64(seed);
    let (mut attempts, mut failures) = (0, 0);
    let (mut sum, mut sum2, mut max) = (0.0, 0.0, 0.0f64);
    let mut max_axis = [0.0f64; 3];
    let mut max_depth_pct = 0.0f64;
    let top = localizer.top();
    let axis = top.optical_axis();
    for p in points {
        for _ in 0..trials.max(1) {
            attempts += 1;
            let boxes = (
                noisy_box(top, p, 40.0, noise_px, &mut rng),
                noisy_box(localizer.side(), p, 40.0, noise_px, &mut rng),
            );
            let (Some(tb), Some(sb)) = boxes else {
                failures += 1;
                continue;
            };
            // The synthetic boxes are squares around a point, not objects cut by the
            // border: the methods' geometry is measured without the border check.
            match localizer.localize_pair(method, &tb, &sb) {
                Ok(l) => {
                    let d = l.position - p;
                    let e = d.norm();
                    sum += e;
                    sum2 += e * e;
                    max = max.max(e);
                    for (m, v) in max_axis.iter_mut().zip(d.iter()) {
                        *m = m.max(v.abs());
                    }
                    let depth = (p - top.position).dot(&axis);
                    max_depth_pct = max_depth_pct.max(100.0 * d.dot(&axis).abs() / depth);
                }
                Err(_) => failures += 1,
            }
        }
    }
    let ok = (attempts - failures).max(1) as f64;
    ErrorStats {
        attempts,
        failures,
        mean_m: sum / ok,
        rms_m: (sum2 / ok).sqrt(),
        max_m: max,
        max_axis_m: max_axis,
        max_depth_pct,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::camera::look_at;
    use crate::vision::config::embedded_sim_vision;
    use crate::vision::config::{CameraConfig, LocalizationConfig};

    fn sim_localizer() -> Localizer {
        let config = embedded_sim_vision();
        Localizer::new(&config.cameras, &config.localization).expect("localizer")
    }

    fn workspace(loc: &Localizer) -> Vec<Vector3<f64>> {
        visible_grid(
            [loc.top(), loc.side()],
            Vector3::new(0.40, 0.05, 0.02),
            Vector3::new(0.90, 0.70, 0.40),
            0.05,
            5.0,
        )
    }

    #[test]
    fn calibrated_round_trip_is_below_a_millimetre_for_the_perpendicular_sim_pair() {
        let loc = sim_localizer();
        let points = workspace(&loc);
        assert!(
            points.len() > 200,
            "only {} grid points visible",
            points.len()
        );
        let s = evaluate(&loc, LocalizationMethod::Calibrated, &points, 0.0, 1, 1);
        assert_eq!(s.failures, 0);
        assert!(s.max_m < 1e-3, "{s:?}");
    }

    #[test]
    fn calibrated_round_trip_is_below_a_millimetre_for_oblique_pairs() {
        let target = Vector3::new(0.6, 0.3, 0.15);
        // Pairs 35° to 120° apart, with paper B's Realsense intrinsics and distortion on one.
        let rigs = [
            ([1.3, 0.3, 0.9], [0.9, 1.0, 0.6]),
            ([0.6, -0.4, 0.8], [1.2, 0.5, 0.5]),
            ([0.4242, 0.5054, 0.8581], [1.1, 0.1, 0.9]),
        ];
        for (a, b) in rigs {
            let cam =
                |name: &str, eye: [f64; 3], d: [f64; 5], f: (f64, f64, f64, f64)| CameraConfig {
                    name: name.into(),
                    width: 640,
                    height: 480,
                    fx: f.0,
                    fy: f.1,
                    cx: f.2,
                    cy: f.3,
                    distortion: d,
                    position: eye,
                    orientation: look_at(&Vector3::from(eye), &target, &Vector3::z())
                        .expect("not degenerate"),
                    fov_diagonal_deg: 78.0,
                };
            let cams = [
                cam(
                    "a",
                    a,
                    [0.1601, -0.3411, -0.0057, -0.0013, 0.0],
                    (617.0269, 616.1555, 325.1717, 225.4922),
                ),
                cam(
                    "b",
                    b,
                    [0.05, -0.08, 0.001, 0.0, 0.01],
                    (500.0, 500.0, 320.0, 240.0),
                ),
            ];
            let loc = Localizer::new(&cams, &LocalizationConfig::default()).expect("localizer");
            let points = visible_grid(
                [loc.top(), loc.side()],
                Vector3::new(0.35, 0.0, 0.0),
                Vector3::new(0.85, 0.6, 0.35),
                0.05,
                5.0,
            );
            assert!(points.len() > 100, "only {} points", points.len());
            let s = evaluate(&loc, LocalizationMethod::Calibrated, &points, 0.0, 1, 2);
            assert_eq!(s.failures, 0, "{a:?} {b:?}");
            assert!(s.max_m < 1e-3, "{a:?} {b:?}: {s:?}");
        }
    }

    #[test]
    fn one_pixel_noise_costs_millimetres_not_centimetres_when_calibrated() {
        let loc = sim_localizer();
        let points = paper_table1_points(loc.top());
        let s = evaluate(&loc, LocalizationMethod::Calibrated, &points, 1.0, 50, 3);
        assert_eq!(s.failures, 0);
        assert!(s.max_m > 0.0 && s.max_m < 0.01, "{s:?}");
        // The noise-free paper method is off by its per-pixel-angle model, more than 1 px
        // of noise costs the calibrated method.
        let p = evaluate(&loc, LocalizationMethod::Paper, &points, 0.0, 1, 3);
        assert!(p.max_m > s.rms_m, "{p:?} vs {s:?}");
    }

    #[test]
    fn table1_points_are_seen_by_both_sim_cameras() {
        let loc = sim_localizer();
        for p in paper_table1_points(loc.top()) {
            for c in [loc.top(), loc.side()] {
                let uv = c.project(&p).expect("in front");
                assert!(c.contains(&uv), "{p} at {uv} in {}", c.name);
            }
        }
    }
}
