//! `[tracking]`: the tracker of paper B §4 and its baselines (SPEC §4).
//!
//! Noise values are variances in SI units per nominal frame of `frame_period_s`
//! (paper B Table 3, read as variances: q1 = 4e-6 m², q2 = 2e-6 (m/s)², q3 = 1e-7 (m/s²)²,
//! R = 1e-4 m², i.e. a measurement standard deviation of 1 cm). For a time step `dt` other
//! than the nominal one the process noise variances are scaled by `dt / frame_period_s`
//! (a random walk's variance grows linearly with time).

use serde::{Deserialize, Serialize};

use super::FilterKind;
use crate::problem::ConfigProblem;

/// How the particle filter draws its new particle set (paper B §4 step 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Resampling {
    /// One uniform offset, N evenly spaced pointers into the cumulative weights: O(N), lowest variance.
    #[default]
    Systematic,
    /// The paper's: N independent uniform draws, each found in the cumulative weights by binary search.
    Multinomial,
}

/// How the particle filter represents velocity and acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PfVariant {
    /// Only the position is sampled; (v, a) per particle is a Kalman filter's Gaussian
    /// (Rao-Blackwellized). See `estimate::particle_filter`.
    #[default]
    Marginalized,
    /// The paper's bootstrap filter: s, v and a are all sampled.
    Bootstrap,
}

/// The measurement likelihood `p(z | x)` of the particle filter (paper B eq. 22).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Likelihood {
    /// The paper's: `exp(-d²/(2R))`.
    Gaussian,
    /// Student-t with `student_t_dof` degrees of freedom and scale² R:
    /// `(1 + d²/(ν R))^(-(ν+1)/2)`; its polynomial tails keep a wrong detection from
    /// wiping out the particle set. The default: it won the benchmark of the README.
    #[default]
    StudentT,
    /// Gaussian plus a uniform outlier density:
    /// `(1-ε) N(d; 0, R) + ε / outlier_range_m`, ε = `outlier_probability`.
    Mixture,
}

/// `[tracking]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingConfig {
    /// Filter the daemon uses: `pf`, `pf-paper`, `kf`, `kf-lf`, `fir`, `avg`, `median` or `linfit`.
    pub filter: FilterKind,
    /// Particles of the x and y axes. Paper B: 32768.
    pub particles: usize,
    /// Particles of the z axis. Objects stand on the table or ride the belt: their height
    /// barely changes, and 4096 particles filter it as well as 32768 (test
    /// `z_with_few_particles_is_as_accurate_as_with_many`; the 1 s prediction of a
    /// noise-free track stays within the x axis' error, where 1024 wander by 2 mm) at an
    /// eighth of the cost; paper B filters x and y only.
    pub z_particles: usize,
    /// `marginalized` (default: velocity and acceleration tracked exactly per particle) or
    /// `bootstrap` (paper B: every state component sampled).
    pub pf_variant: PfVariant,
    /// Process noise variance on the position per nominal frame (m²). Paper B: 4e-6.
    pub q1: f64,
    /// Process noise variance on the velocity per nominal frame ((m/s)²). Paper B: 2e-6.
    pub q2: f64,
    /// Process noise variance on the acceleration per nominal frame ((m/s²)²). Paper B: 1e-7.
    pub q3: f64,
    /// Measurement noise variance (m²) when a measurement brings no covariance. Paper B: 1e-4.
    pub r: f64,
    /// Frame period the process noise variances are given for (s). Paper B: dt = 0.033.
    pub frame_period_s: f64,
    /// Standard deviation of the initial velocity around 0 (m/s), for PF particles and KF covariance.
    /// (The paper starts every particle at the first detection and says nothing about velocity.)
    pub init_velocity_std: f64,
    /// Standard deviation of the initial acceleration around 0 (m/s²).
    pub init_acceleration_std: f64,
    /// `systematic` (default) or `multinomial` (the paper's).
    pub resampling: Resampling,
    /// Resample when the effective sample size `1/Σw²` is below this fraction of N;
    /// 1.0 = every frame, as the paper does.
    pub ess_threshold: f64,
    /// `student_t` (default), `gaussian` (the paper's) or `mixture`.
    pub likelihood: Likelihood,
    /// Degrees of freedom ν of the Student-t likelihood (> 0).
    pub student_t_dof: f64,
    /// ε of the mixture likelihood: probability that a detection is wrong (0 ≤ ε < 1).
    pub outlier_probability: f64,
    /// Width (m) over which a wrong detection is uniformly spread, for the mixture likelihood.
    pub outlier_range_m: f64,
    /// Particle filter divergence gate, in measurement standard deviations √R: see the next key.
    pub divergence_gate_sigma: f64,
    /// When no particle comes within the gate for this many consecutive frames, the particle
    /// filter has lost the target and re-initializes at the measurement.
    pub divergence_frames: u32,
    /// Without an accepted detection for this long (s) the target is lost; the next
    /// detection re-initializes the filter.
    pub loss_time_s: f64,
    /// Seed of the particle filter's random numbers (deterministic for a seed).
    pub seed: u64,
    /// Default prediction horizon (s) of `graspd track`. Paper B: Δt = 1 s.
    pub horizon_s: f64,
    /// Window (samples) of the moving average, median, linear fit and KF-LF fit; taps of the FIR.
    pub window: usize,
    /// Correct the lag of the FIR, moving average and median with a second pass (Brown's
    /// double smoothing, see `estimate::classic`); `false` = the paper's lagging filters.
    pub classic_trend_correction: bool,
    /// Cut-off of the FIR low-pass as a fraction of the frame rate (cycles per sample, 0 < c < 0.5).
    pub fir_cutoff: f64,
    /// Lower corner (m, base frame) of the box a measurement must lie in; outside = wrong detection.
    pub workspace_min: [f64; 3],
    /// Upper corner (m, base frame) of that box.
    pub workspace_max: [f64; 3],
    /// `graspd track --compare` leaves the first this many seconds of a track out of the
    /// MSEs (every filter starts without a velocity; the start-up transient would dominate).
    pub compare_warmup_s: f64,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        TrackingConfig {
            filter: FilterKind::Pf,
            particles: 32768,
            z_particles: 4096,
            pf_variant: PfVariant::Marginalized,
            q1: 4e-6,
            q2: 2e-6,
            q3: 1e-7,
            r: 1e-4,
            frame_period_s: 0.033,
            init_velocity_std: 0.3,
            init_acceleration_std: 0.5,
            resampling: Resampling::Systematic,
            ess_threshold: 1.0,
            likelihood: Likelihood::StudentT,
            student_t_dof: 3.0,
            outlier_probability: 0.05,
            outlier_range_m: 0.5,
            divergence_gate_sigma: 5.0,
            divergence_frames: 5,
            loss_time_s: 1.0,
            seed: 1,
            horizon_s: 1.0,
            window: 15,
            classic_trend_correction: true,
            fir_cutoff: 0.1,
            workspace_min: [-1.5, -1.5, -0.5],
            workspace_max: [1.5, 1.5, 1.5],
            compare_warmup_s: 1.0,
        }
    }
}

/// Paper B Table 3's particle count N.
pub const PAPER_B_PARTICLES: usize = 32768;

impl TrackingConfig {
    /// The particle filter of paper B as published (§4, Algorithm 1, Table 3), on this
    /// configuration's clock, workspace, loss time, initial spread and seed: the bootstrap
    /// filter (s, v, a all sampled), the Gaussian likelihood `exp(−d²/(2R))`, multinomial
    /// resampling (N uniform draws located in the cumulative weights by binary search) every
    /// frame, N = 32768, q1 = 4e-6, q2 = 2e-6, q3 = 1e-7, R = 1e-4 (SI variances, SPEC §4) per
    /// frame of dt = 0.033 s. The paper has no divergence restart: it is switched off.
    pub fn paper_b_particle_filter(&self) -> TrackingConfig {
        TrackingConfig {
            filter: FilterKind::PfPaper,
            particles: PAPER_B_PARTICLES,
            pf_variant: PfVariant::Bootstrap,
            q1: 4e-6,
            q2: 2e-6,
            q3: 1e-7,
            r: 1e-4,
            frame_period_s: 0.033,
            resampling: Resampling::Multinomial,
            ess_threshold: 1.0,
            likelihood: Likelihood::Gaussian,
            divergence_frames: u32::MAX,
            ..self.clone()
        }
    }
}

fn bad(key: &str, message: String) -> Result<(), ConfigProblem> {
    Err(ConfigProblem {
        key: format!("tracking.{key}"),
        message,
    })
}

fn positive(key: &str, v: f64) -> Result<(), ConfigProblem> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        bad(key, format!("is {v}; must be a finite number > 0"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), ConfigProblem> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        bad(key, format!("is {v}; must be a finite number >= 0"))
    }
}

/// Largest particle count accepted (per axis): 2^22, 100 MB of buffers for three axes.
pub const MAX_PARTICLES: usize = 1 << 22;
/// Largest window accepted (samples).
pub const MAX_WINDOW: usize = 10_000;

impl TrackingConfig {
    /// Checks every value; returns the first problem.
    pub fn validate(&self) -> Result<(), ConfigProblem> {
        if !(1..=MAX_PARTICLES).contains(&self.particles) {
            bad(
                "particles",
                format!("is {}; allowed 1 to {MAX_PARTICLES}", self.particles),
            )?;
        }
        if !(1..=MAX_PARTICLES).contains(&self.z_particles) {
            bad(
                "z_particles",
                format!("is {}; allowed 1 to {MAX_PARTICLES}", self.z_particles),
            )?;
        }
        non_negative("q1", self.q1)?;
        non_negative("q2", self.q2)?;
        non_negative("q3", self.q3)?;
        positive("r", self.r)?;
        positive("frame_period_s", self.frame_period_s)?;
        non_negative("init_velocity_std", self.init_velocity_std)?;
        non_negative("init_acceleration_std", self.init_acceleration_std)?;
        if !(self.ess_threshold > 0.0 && self.ess_threshold <= 1.0) {
            bad(
                "ess_threshold",
                format!(
                    "is {}; must be in (0, 1] (fraction of the particle count; 1 = resample every frame)",
                    self.ess_threshold
                ),
            )?;
        }
        positive("student_t_dof", self.student_t_dof)?;
        if !(self.outlier_probability >= 0.0 && self.outlier_probability < 1.0) {
            bad(
                "outlier_probability",
                format!("is {}; must be in [0, 1)", self.outlier_probability),
            )?;
        }
        positive("outlier_range_m", self.outlier_range_m)?;
        positive("divergence_gate_sigma", self.divergence_gate_sigma)?;
        if self.divergence_frames == 0 {
            bad("divergence_frames", "is 0; must be at least 1".into())?;
        }
        positive("loss_time_s", self.loss_time_s)?;
        non_negative("horizon_s", self.horizon_s)?;
        if !(1..=MAX_WINDOW).contains(&self.window) {
            bad(
                "window",
                format!("is {}; allowed 1 to {MAX_WINDOW} samples", self.window),
            )?;
        }
        if !(self.fir_cutoff > 0.0 && self.fir_cutoff < 0.5) {
            bad(
                "fir_cutoff",
                format!(
                    "is {}; must be in (0, 0.5) cycles per sample",
                    self.fir_cutoff
                ),
            )?;
        }
        for i in 0..3 {
            let (lo, hi) = (self.workspace_min[i], self.workspace_max[i]);
            if !lo.is_finite() {
                bad(
                    &format!("workspace_min[{i}]"),
                    format!("is {lo}; must be finite"),
                )?;
            }
            if !hi.is_finite() {
                bad(
                    &format!("workspace_max[{i}]"),
                    format!("is {hi}; must be finite"),
                )?;
            }
            if lo >= hi {
                bad(
                    &format!("workspace_max[{i}]"),
                    format!("is {hi}; must be greater than workspace_min[{i}] = {lo}"),
                )?;
            }
        }
        non_negative("compare_warmup_s", self.compare_warmup_s)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_the_papers() {
        let c = TrackingConfig::default();
        assert_eq!(c.validate(), Ok(()));
        assert_eq!(c.particles, 32768);
        assert_eq!((c.q1, c.q2, c.q3, c.r), (4e-6, 2e-6, 1e-7, 1e-4));
    }

    #[test]
    fn bad_values_name_their_key() {
        let cases: Vec<(TrackingConfig, &str)> = vec![
            (
                TrackingConfig {
                    particles: 0,
                    ..Default::default()
                },
                "tracking.particles",
            ),
            (
                TrackingConfig {
                    z_particles: MAX_PARTICLES + 1,
                    ..Default::default()
                },
                "tracking.z_particles",
            ),
            (
                TrackingConfig {
                    q2: f64::NAN,
                    ..Default::default()
                },
                "tracking.q2",
            ),
            (
                TrackingConfig {
                    r: 0.0,
                    ..Default::default()
                },
                "tracking.r",
            ),
            (
                TrackingConfig {
                    ess_threshold: 1.5,
                    ..Default::default()
                },
                "tracking.ess_threshold",
            ),
            (
                TrackingConfig {
                    outlier_probability: 1.0,
                    ..Default::default()
                },
                "tracking.outlier_probability",
            ),
            (
                TrackingConfig {
                    window: 0,
                    ..Default::default()
                },
                "tracking.window",
            ),
            (
                TrackingConfig {
                    fir_cutoff: 0.5,
                    ..Default::default()
                },
                "tracking.fir_cutoff",
            ),
            (
                TrackingConfig {
                    workspace_max: [1.0, -2.0, 1.0],
                    ..Default::default()
                },
                "tracking.workspace_max[1]",
            ),
        ];
        for (c, key) in cases {
            let p = c.validate().expect_err(key);
            assert_eq!(p.key, key, "{}", p.message);
        }
    }
}
