//! How the batch trials' cameras err like the real rig's (issue 12 point 2).
//!
//! **Calibration error.** Each trial draws the *true* cameras around the configured
//! (calibrated) ones; boxes are projected through the true cameras and localized with the
//! configured ones, so the localizer always works with a slightly wrong model. Per camera:
//! position `t_true = t + δt`, `δt ~ N(0, (σ_p/√3)² I₃)`; orientation
//! `R_true = exp([δθ]×) R`, `δθ ~ N(0, (σ_r/√3)² I₃)` (base frame); focal lengths
//! `f_true = f (1 + ε)`, `ε ~ N(0, σ_f²)` (one ε for fx and fy). So σ_p and σ_r are the RMS
//! of the position error's length and of the rotation angle:
//! `calibration_error_position_m`, `calibration_error_rotation_deg`,
//! `calibration_error_focal_fraction` of `[world.perception]`.
//!
//! **Box errors** per class, per box edge (outward positive: a larger box is positive),
//! `e = b + n`: `b` the class's bias (px), `n` a Gaussian core `N(0, σ²)` truncated at 3σ with
//! probability `1 − p`, else a tail `±(3σ + X)`, `X` exponential with mean `m` (px). The
//! parameters are fitted ([`fit_box_errors`]) to the shipped detector on renders by
//! `graspd sim-fit-boxes`: b the median, σ = 1.4826 · MAD (robust to the tail), p the
//! fraction of `|e − b| > 3σ`, and m so that the model's mean square equals the measured
//! one: `E[n²] = (1 − p) κ σ² + p (9σ² + 6σm + 2m²)` with `κ = 0.97334` the variance
//! factor of a normal truncated at 3σ (the detector's tail is heavier than exponential,
//! so the mean excess would understate the RMS by up to 15 %).
//!
//! **Dropouts in bursts** (a two-state Gilbert–Elliott chain per camera and frame): in the
//! good state a frame gives no box with probability `drop_good`, in the bad state (motion
//! blur, glare, a detector that lost the object for a while) with `drop_bad`; the chain goes
//! good → bad with `enter_bad` and bad → good with `leave_bad` per frame, so bursts last
//! `1/leave_bad` frames on average and the mean miss rate is
//! `π_B drop_bad + (1 − π_B) drop_good`, `π_B = enter_bad / (enter_bad + leave_bad)`.

use std::f64::consts::PI;

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Exp, Normal};
use serde::{Deserialize, Serialize};

use crate::object::ObjectClass;
use crate::vision::config::CameraConfig;

/// The per-edge box error model of one class (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxErrorModel {
    /// Mean outward error of an edge (px).
    pub bias_px: f64,
    /// σ of the Gaussian core (px).
    pub core_px: f64,
    /// Probability that an edge's error is in the tail (beyond 3σ).
    pub tail_probability: f64,
    /// Mean excess of a tail error over 3σ (px).
    pub tail_excess_px: f64,
    /// RMS of the measured edge errors (px), for the check that the model reproduces it.
    pub measured_rms_px: f64,
    /// 99th percentile of the measured |edge error| (px).
    pub measured_p99_px: f64,
    /// Edges measured.
    pub measured_edges: usize,
}

impl BoxErrorModel {
    /// One edge's error (px).
    pub fn sample(&self, rng: &mut impl Rng) -> f64 {
        let sigma = self.core_px.max(0.0);
        if rng.random::<f64>() < self.tail_probability {
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            let excess =
                Exp::new(1.0 / self.tail_excess_px.max(1e-9)).map_or(0.0, |d| d.sample(rng));
            return self.bias_px + sign * (3.0 * sigma + excess);
        }
        let Ok(n) = Normal::new(0.0, sigma) else {
            return self.bias_px;
        };
        loop {
            let e: f64 = n.sample(rng);
            if e.abs() <= 3.0 * sigma {
                return self.bias_px + e;
            }
        }
    }
}

fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// The `q`-quantile (0–1) of sorted values (nearest rank).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[k - 1]
}

/// RMS and 99th percentile of `|e|` of edge errors.
pub fn rms_and_p99(errors: &[f64]) -> (f64, f64) {
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt();
    let mut abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
    abs.sort_by(f64::total_cmp);
    (rms, quantile(&abs, 0.99))
}

/// Variance of a standard normal truncated to ±3: `1 − 6 φ(3) / (2 Φ(3) − 1)`.
const TRUNCATED_3_SIGMA_VARIANCE: f64 = 0.973_34;

/// The tail's mean excess `m` for which the model's mean square noise is `mean_square`.
fn tail_excess_matching(mean_square: f64, core: f64, p: f64) -> Option<f64> {
    if p <= 0.0 {
        return None;
    }
    let tail2 = (mean_square - (1.0 - p) * TRUNCATED_3_SIGMA_VARIANCE * core * core) / p;
    let disc = 8.0 * tail2 - 36.0 * core * core;
    let m = (-6.0 * core + disc.max(0.0).sqrt()) / 4.0;
    (disc > 0.0 && m.is_finite() && m > 0.0).then_some(m)
}

/// Fits [`BoxErrorModel`] to measured edge errors (px, outward positive); `None` without
/// finite errors.
pub fn fit_box_errors(errors: &[f64]) -> Option<BoxErrorModel> {
    let mut e: Vec<f64> = errors.iter().copied().filter(|v| v.is_finite()).collect();
    if e.is_empty() {
        return None;
    }
    e.sort_by(f64::total_cmp);
    let bias = median(&e);
    let mut dev: Vec<f64> = e.iter().map(|v| (v - bias).abs()).collect();
    dev.sort_by(f64::total_cmp);
    let core = (1.4826 * median(&dev)).max(1e-3);
    let tail: Vec<f64> = dev.iter().filter(|d| **d > 3.0 * core).copied().collect();
    let tail_probability = tail.len() as f64 / dev.len() as f64;
    let (rms, p99) = rms_and_p99(&e);
    let tail_excess = tail_excess_matching(rms * rms - bias * bias, core, tail_probability)
        .unwrap_or_else(|| {
            if tail.is_empty() {
                core
            } else {
                tail.iter().map(|d| d - 3.0 * core).sum::<f64>() / tail.len() as f64
            }
        });
    Some(BoxErrorModel {
        bias_px: bias,
        core_px: core,
        tail_probability,
        tail_excess_px: tail_excess,
        measured_rms_px: rms,
        measured_p99_px: p99,
        measured_edges: e.len(),
    })
}

/// Fits a visible-fraction threshold (`border_min_visible` for objects cut by the image
/// border, `occlusion_min_visible` for objects the arm or hand partly hides): from samples
/// `(fraction of the object's outline inside the image / not hidden, whether the detector
/// found it)`,
/// the threshold `t` for which "detected iff fraction ≥ t" misclassifies the fewest
/// samples (ties: the smallest such `t`). `None` without samples or with a non-finite
/// fraction.
pub fn fit_visibility_threshold(samples: &[(f64, bool)]) -> Option<f64> {
    if samples.is_empty() || samples.iter().any(|(f, _)| !f.is_finite()) {
        return None;
    }
    let mut s = samples.to_vec();
    s.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Threshold above every sample: every detected one is misclassified.
    let mut best = (s.iter().filter(|(_, d)| *d).count(), f64::INFINITY);
    // Candidate thresholds at each sample's fraction, from the top: lowering `t` to
    // `s[i].0` classifies s[i..] as detected.
    let mut errors = best.0;
    for i in (0..s.len()).rev() {
        errors = if s[i].1 { errors - 1 } else { errors + 1 };
        if i > 0 && s[i - 1].0 == s[i].0 {
            continue;
        }
        if errors <= best.0 {
            best = (errors, s[i].0);
        }
    }
    Some(best.1.min(1.0))
}

/// Fits `occlusion_min_visible` from samples `(fraction of the object's outline visible
/// past the arm's and hand's capsules, whether the detector found it in the render)`
/// (`graspd sim-fit-boxes --occlusion-scenes`): [`fit_visibility_threshold`] over the
/// views with part of the outline hidden (a clear view, fraction 1, says nothing about
/// how much hiding the detector survives). `None` without a hidden view.
pub fn fit_occlusion_visibility(samples: &[(f64, bool)]) -> Option<f64> {
    let hidden: Vec<(f64, bool)> = samples.iter().copied().filter(|(f, _)| *f < 1.0).collect();
    fit_visibility_threshold(&hidden)
}

/// `[world.perception.box_error]`: one model per class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxErrors {
    /// The orange's.
    pub orange: BoxErrorModel,
    /// The bottle's.
    pub bottle: BoxErrorModel,
    /// The bowl's.
    pub bowl: BoxErrorModel,
}

impl BoxErrors {
    /// The model of `class`.
    pub fn of(&self, class: ObjectClass) -> &BoxErrorModel {
        match class {
            ObjectClass::Orange => &self.orange,
            ObjectClass::Bottle => &self.bottle,
            ObjectClass::Bowl => &self.bowl,
        }
    }
}

/// `[world.perception.dropout]`: the Gilbert–Elliott chain of missed detections.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DropoutConfig {
    /// Per-frame probability good → bad.
    pub enter_bad: f64,
    /// Per-frame probability bad → good (1 / mean burst length in frames).
    pub leave_bad: f64,
    /// Probability of no box in the good state.
    pub drop_good: f64,
    /// Probability of no box in the bad state.
    pub drop_bad: f64,
}

impl Default for DropoutConfig {
    /// Mean miss rate 3.3 % per camera frame = 1 − AP_far of YOLOv4 in paper B's Table 1
    /// (96.7 % at 1 m); bursts of 5 frames (170 ms) on average: our assumption (the papers
    /// give no burst statistics).
    fn default() -> Self {
        DropoutConfig {
            enter_bad: 0.01,
            leave_bad: 0.2,
            drop_good: 0.01,
            drop_bad: 0.5,
        }
    }
}

impl DropoutConfig {
    /// The chain's long-run miss rate.
    pub fn mean_miss_rate(&self) -> f64 {
        let s = self.enter_bad + self.leave_bad;
        let bad = if s > 0.0 { self.enter_bad / s } else { 0.0 };
        bad * self.drop_bad + (1.0 - bad) * self.drop_good
    }
}

/// One camera's Gilbert–Elliott state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropoutChain {
    bad: bool,
}

impl DropoutChain {
    /// Advances one frame; true when this frame gives no box.
    pub fn drops(&mut self, c: &DropoutConfig, rng: &mut impl Rng) -> bool {
        let switch = if self.bad { c.leave_bad } else { c.enter_bad };
        if rng.random::<f64>() < switch {
            self.bad = !self.bad;
        }
        let p = if self.bad { c.drop_bad } else { c.drop_good };
        rng.random::<f64>() < p
    }
}

/// The calibration error's size (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationError {
    /// RMS length of a camera's position error (m).
    pub position_m: f64,
    /// RMS angle of a camera's rotation error (deg).
    pub rotation_deg: f64,
    /// σ of the relative focal-length error.
    pub focal_fraction: f64,
}

fn normal3(rng: &mut impl Rng, sigma: f64) -> Vector3<f64> {
    match Normal::new(0.0, sigma.max(0.0)) {
        Ok(n) => Vector3::new(n.sample(rng), n.sample(rng), n.sample(rng)),
        Err(_) => Vector3::zeros(),
    }
}

/// A camera as it really is, drawn around its calibrated configuration `c`.
pub fn true_camera(c: &CameraConfig, e: &CalibrationError, rng: &mut impl Rng) -> CameraConfig {
    let dp = normal3(rng, e.position_m / 3f64.sqrt());
    let dtheta = normal3(rng, e.rotation_deg.to_radians() / 3f64.sqrt());
    let focal = match Normal::new(0.0, e.focal_fraction.max(0.0)) {
        Ok(n) => 1.0 + n.sample(rng),
        Err(_) => 1.0,
    };
    let [x, y, z, w] = c.orientation;
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
    let q = UnitQuaternion::from_scaled_axis(dtheta) * q;
    let mut out = c.clone();
    out.position = [
        c.position[0] + dp.x,
        c.position[1] + dp.y,
        c.position[2] + dp.z,
    ];
    out.orientation = [q.i, q.j, q.k, q.w];
    out.fx = c.fx * focal;
    out.fy = c.fy * focal;
    out
}

/// A wrong detection's displacement: `d` uniform in `[lo, hi]` px, direction uniform.
pub fn outlier_shift(rng: &mut impl Rng, range: [f64; 2]) -> (f64, f64) {
    let [lo, hi] = range;
    let d = if hi > lo {
        rng.random_range(lo..=hi)
    } else {
        lo
    };
    let a = rng.random_range(0.0..2.0 * PI);
    (d * a.cos(), d * a.sin())
}

/// A non-negative delay `mean + N(0, jitter²)`, at least half the mean.
pub fn jittered(rng: &mut impl Rng, mean: f64, jitter: f64) -> f64 {
    let n = Normal::new(0.0, jitter.max(0.0)).map_or(0.0, |d| d.sample(rng));
    (mean + n).max(0.5 * mean).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::SmallRng;

    fn measured_like(rng: &mut SmallRng) -> Vec<f64> {
        // A heavy-tailed "measurement": Gaussian 1.5 px core + 4 % Laplace-like tail, +0.5 px bias.
        (0..40_000)
            .map(|_| {
                if rng.random::<f64>() < 0.04 {
                    let s = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    0.5 + s * (5.0 + Exp::new(1.0 / 6.0).expect("exp").sample(rng))
                } else {
                    0.5 + Normal::new(0.0, 1.5).expect("n").sample(rng)
                }
            })
            .collect()
    }

    #[test]
    fn a_fitted_model_reproduces_rms_and_tail_of_what_it_was_fitted_to() {
        let mut rng = SmallRng::seed_from_u64(3);
        let measured = measured_like(&mut rng);
        let m = fit_box_errors(&measured).expect("fit");
        let sampled: Vec<f64> = (0..40_000).map(|_| m.sample(&mut rng)).collect();
        let (rms, p99) = rms_and_p99(&sampled);
        assert!(
            (rms / m.measured_rms_px - 1.0).abs() < 0.1,
            "{rms} vs {}",
            m.measured_rms_px
        );
        assert!(
            (p99 / m.measured_p99_px - 1.0).abs() < 0.15,
            "{p99} vs {}",
            m.measured_p99_px
        );
        assert!((m.bias_px - 0.5).abs() < 0.1, "{m:?}");
    }

    #[test]
    fn the_configured_models_reproduce_the_measured_detector_errors() {
        // config/sim.toml's tables come from `graspd sim-fit-boxes`; sampling each class's
        // model must give the RMS (matched by the fit: within 5 %) and the tail (99th
        // percentile; the one-parameter exponential tail gets it within 20 %: +15 % for the
        // bottle, whose measured tail is heavier than exponential) that were measured.
        let config = crate::config::Config::embedded_sim().expect("config");
        let mut rng = SmallRng::seed_from_u64(11);
        for class in ObjectClass::ALL {
            let m = config.world.perception.box_error.of(class);
            assert!(m.measured_edges > 1000, "{class:?}: {m:?}");
            let sampled: Vec<f64> = (0..60_000).map(|_| m.sample(&mut rng)).collect();
            let (rms, p99) = rms_and_p99(&sampled);
            assert!(
                (rms / m.measured_rms_px - 1.0).abs() < 0.05,
                "{class:?}: RMS {rms} vs measured {}",
                m.measured_rms_px
            );
            assert!(
                (p99 / m.measured_p99_px - 1.0).abs() < 0.2,
                "{class:?}: p99 {p99} vs measured {}",
                m.measured_p99_px
            );
        }
    }

    #[test]
    fn the_chain_drops_in_bursts_at_its_mean_rate() {
        let c = DropoutConfig::default();
        let mut rng = SmallRng::seed_from_u64(5);
        let mut chain = DropoutChain::default();
        let drops: Vec<bool> = (0..200_000).map(|_| chain.drops(&c, &mut rng)).collect();
        let rate = drops.iter().filter(|d| **d).count() as f64 / drops.len() as f64;
        assert!((rate - c.mean_miss_rate()).abs() < 0.005, "{rate}");
        // Bursts: a drop follows a drop far more often than the mean rate.
        let pairs = drops.windows(2).filter(|w| w[0]).count() as f64;
        let both = drops.windows(2).filter(|w| w[0] && w[1]).count() as f64;
        assert!(both / pairs > 3.0 * rate, "{}", both / pairs);
    }

    #[test]
    fn true_cameras_err_by_the_configured_rms() {
        let c = crate::config::Config::embedded_sim()
            .expect("config")
            .cameras[0]
            .clone();
        let e = CalibrationError {
            position_m: 0.01,
            rotation_deg: 0.5,
            focal_fraction: 0.01,
        };
        let mut rng = SmallRng::seed_from_u64(9);
        let n = 4000;
        let (mut p2, mut a2, mut f2) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let t = true_camera(&c, &e, &mut rng);
            let dp = Vector3::from(t.position) - Vector3::from(c.position);
            p2 += dp.norm_squared();
            let q = |o: [f64; 4]| {
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o[3], o[0], o[1], o[2]))
            };
            a2 += q(t.orientation)
                .angle_to(&q(c.orientation))
                .to_degrees()
                .powi(2);
            f2 += (t.fx / c.fx - 1.0).powi(2);
        }
        let rms = |s: f64| (s / n as f64).sqrt();
        assert!((rms(p2) / 0.01 - 1.0).abs() < 0.05, "{}", rms(p2));
        assert!((rms(a2) / 0.5 - 1.0).abs() < 0.05, "{}", rms(a2));
        assert!((rms(f2) / 0.01 - 1.0).abs() < 0.05, "{}", rms(f2));
    }
    #[test]
    fn the_border_threshold_separates_detected_from_missed() {
        let mut samples: Vec<(f64, bool)> =
            (0..50).map(|i| (f64::from(i) / 100.0, false)).collect();
        samples.extend((60..100).map(|i| (f64::from(i) / 100.0, true)));
        assert_eq!(fit_visibility_threshold(&samples), Some(0.6));
        // One detection below and one miss above the boundary do not move it.
        samples.push((0.2, true));
        samples.push((0.9, false));
        assert_eq!(fit_visibility_threshold(&samples), Some(0.6));
        assert_eq!(fit_visibility_threshold(&[]), None);
        assert_eq!(fit_visibility_threshold(&[(f64::NAN, true)]), None);
        // Nothing detected: no threshold below 1 explains it.
        assert_eq!(
            fit_visibility_threshold(&[(0.3, false), (0.8, false)]),
            Some(1.0)
        );
    }

    #[test]
    fn the_occlusion_threshold_is_fitted_on_the_hidden_views_only() {
        // Detection falls off with the visible fraction: always found above 0.4, by a
        // coin toss from 0.1 to 0.4 (more often the more is visible), never below 0.1.
        let mut rng = SmallRng::seed_from_u64(3);
        let mut samples: Vec<(f64, bool)> = (0..2000)
            .map(|_| {
                let f: f64 = rng.random_range(0.0..1.0);
                let p = ((f - 0.1) / 0.3).clamp(0.0, 1.0);
                (f, rng.random::<f64>() < p)
            })
            .collect();
        // The fewest misclassified: where the detection probability crosses one half.
        let t = fit_occlusion_visibility(&samples).expect("hidden views");
        assert!((t - 0.25).abs() < 0.03, "{t}");
        // Views with nothing hidden do not move it, however many were missed.
        samples.extend((0..3000).map(|k| (1.0, k % 2 == 0)));
        assert_eq!(fit_occlusion_visibility(&samples), Some(t));
        assert_eq!(fit_occlusion_visibility(&[(1.0, true), (1.0, false)]), None);
    }
}
