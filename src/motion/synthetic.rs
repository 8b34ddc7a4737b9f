//! Synthetic demonstrations for tests, benches and scripted simulations: a
//! minimum-jerk position profile and a slerp of the orientation along the same
//! profile. These are not recorded demonstrations (those come from teach mode).
//!
//! Minimum jerk (Flash & Hogan 1985), with `s = t/T ∈ [0, 1]`:
//! `p(t) = p0 + (p1 − p0)·(10 s³ − 15 s⁴ + 6 s⁵)`, at rest at both ends;
//! `q(t) = slerp(q0, q1, 10 s³ − 15 s⁴ + 6 s⁵)`.

use nalgebra::{UnitQuaternion, Vector3};

use super::cartesian::Pose;
use super::demo::{DemoSample, Demonstration};
use super::rollout::slerp_short;

/// The minimum-jerk profile `10 s³ − 15 s⁴ + 6 s⁵`, clamped to `s ∈ [0, 1]`.
pub fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// Shape of a synthetic demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoShape {
    /// First pose.
    pub start: Pose,
    /// Last pose.
    pub goal: Pose,
    /// Duration (s).
    pub duration_s: f64,
    /// Sample rate (Hz).
    pub rate_hz: f64,
}

impl Default for DemoShape {
    /// A 10 cm move (6, 6.4, −4.8 cm) with a 45° turn about the base axis
    /// (0, 0.6, 0.8), over 2 s at 1 kHz, from a hand-pointing-down pose.
    fn default() -> Self {
        let q0 = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        let turn = UnitQuaternion::from_scaled_axis(
            Vector3::new(0.0, 0.6, 0.8) * std::f64::consts::FRAC_PI_4,
        );
        DemoShape {
            start: Pose::new(Vector3::new(0.45, 0.0, 0.35), q0),
            goal: Pose::new(Vector3::new(0.51, 0.064, 0.302), turn * q0),
            duration_s: 2.0,
            rate_hz: 1000.0,
        }
    }
}

/// The samples of a synthetic demonstration (at least 2).
pub fn min_jerk_samples(shape: &DemoShape) -> Vec<DemoSample> {
    let n = ((shape.duration_s * shape.rate_hz).round().max(1.0) as usize) + 1;
    (0..n)
        .map(|k| {
            let t = if k + 1 == n {
                shape.duration_s
            } else {
                k as f64 / shape.rate_hz
            };
            let s = min_jerk(t / shape.duration_s);
            let p = shape.start.position + (shape.goal.position - shape.start.position) * s;
            let q = slerp_short(&shape.start.orientation, &shape.goal.orientation, s);
            DemoSample {
                t,
                pose: Pose::new(p, q),
            }
        })
        .collect()
}

/// A synthetic demonstration.
///
/// # Panics
/// When the shape makes an invalid demonstration (fewer than 10 samples, gaps over
/// 0.1 s, non-finite values): a programming error in a test, not input.
pub fn min_jerk_demo(shape: &DemoShape) -> Demonstration {
    let metadata = vec![
        "synthetic: minimum-jerk position, slerp orientation".to_string(),
        format!("rate: {} Hz", shape.rate_hz),
    ];
    match Demonstration::from_samples(min_jerk_samples(shape), metadata, "<synthetic>") {
        Ok(d) => d,
        Err(e) => panic!("invalid synthetic demonstration shape {shape:?}: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_is_at_rest_at_both_ends() {
        assert_eq!(min_jerk(0.0), 0.0);
        assert_eq!(min_jerk(1.0), 1.0);
        assert!((min_jerk(0.5) - 0.5).abs() < 1e-15);
        let h = 1e-6;
        assert!((min_jerk(1.0) - min_jerk(1.0 - h)).abs() < 1e-12);
    }

    #[test]
    fn default_demo_is_a_10_cm_move_with_a_45_degree_turn() {
        let d = min_jerk_demo(&DemoShape::default());
        assert_eq!(d.samples().len(), 2001);
        assert!(((d.end().position - d.start().position).norm() - 0.1).abs() < 1e-12);
        let turn = d.start().orientation.angle_to(&d.end().orientation);
        assert!((turn - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    }
}
