//! Estimation: tracking and prediction of an object's position (paper B §4–5, SPEC §4–5).
//!
//! Detections arrive as positions in the robot's base frame (m), stamped with the capture
//! time of their frame (s, monotonic clock). A [`Tracker`] filters them and predicts where
//! the object will be when the arm gets there.
//!
//! Each axis is filtered independently with the constant-acceleration model of paper B
//! eqs. 13–17: state `[s, v, a]`, `x_k = F(dt) x_{k-1} + q_k`,
//! `F(dt) = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]]`, `z_k = H x_k + r_k`, `H = [1, 0, 0]`,
//! process noise variances q1 (m²), q2 ((m/s)²), q3 ((m/s²)²) per frame and measurement
//! variance R (m²) — paper B Table 3's values read as SI variances (SPEC §4).
//! Prediction is `x_pre = H F(Δt) x_out` (eqs. 27–28).
//!
//! - [`tracker`]: the [`Tracker`] trait, the measurement guard (NaN, infinite, out of the
//!   workspace, time not increasing: rejected and counted), loss and re-initialization,
//!   latency compensation by capture time;
//! - [`particle_filter`]: the particle filter of paper B Algorithm 1 (eqs. 18–28), with
//!   multinomial (the paper's) or systematic resampling and a heavy-tailed likelihood;
//! - [`kalman`]: the Kalman filter on the same model; [`kf_linfit`]: KF-LF;
//! - [`classic`]: FIR, moving average, median and linear-fit filters (paper B Table 2);
//! - [`track_file`]: the CSV track format of `graspd track` (the simulated belt tracks of
//!   `graspd track-gen` come from `crate::sim::belt_track`); [`compare`]: paper B
//!   Table 2's filter and prediction MSEs.
//!
//! ```
//! use graspd::estimate::{build_tracker, FilterKind, Observation, TrackingConfig};
//! let config = TrackingConfig { particles: 1024, ..Default::default() };
//! let mut tracker = build_tracker(FilterKind::Pf, &config);
//! for k in 0..60 {
//!     let t = k as f64 / 30.0; // capture time (s)
//!     tracker.update(t, &Observation::at(0.2 + 0.06 * t, 0.4, 0.0)).unwrap();
//! }
//! let at_meeting = tracker.predict(2.0 + 1.0).unwrap(); // 1 s after the last frame
//! assert!((at_meeting.position.x - (0.2 + 0.06 * 3.0)).abs() < 0.01);
//! ```

pub mod classic;
pub mod compare;
pub mod kalman;
pub mod kf_linfit;
pub mod particle_filter;
pub mod track_file;
pub mod tracker;
mod tracking_config;
pub mod ziggurat;

pub use tracker::{
    AxisFilter, AxisState, AxisTracker, Observation, Rejection, TrackEstimate, Tracker,
    TrackerStats, Update,
};
pub use tracking_config::{
    Likelihood, MAX_PARTICLES, MAX_WINDOW, PfVariant, Resampling, TrackingConfig,
};

use serde::{Deserialize, Serialize};

/// The filters behind [`Tracker`] (paper B Table 2's set).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub enum FilterKind {
    /// Particle filter (paper B Algorithm 1) with this crate's defaults of `[tracking]`
    /// (Rao-Blackwellized, Student-t likelihood, systematic resampling, divergence restart).
    #[default]
    #[serde(rename = "pf")]
    Pf,
    /// Paper B's particle filter as published, whatever `[tracking]` says about the particle
    /// filter: bootstrap (s, v, a sampled), Gaussian likelihood, multinomial resampling every
    /// frame, Table 3's N and noise variances, no divergence restart
    /// ([`TrackingConfig::paper_b_particle_filter`]).
    #[serde(rename = "pf-paper")]
    PfPaper,
    /// Kalman filter, same model.
    #[serde(rename = "kf")]
    Kf,
    /// Kalman filter with linear-fit prediction.
    #[serde(rename = "kf-lf")]
    KfLf,
    /// FIR low-pass.
    #[serde(rename = "fir")]
    Fir,
    /// Moving average.
    #[serde(rename = "avg")]
    Avg,
    /// Running median.
    #[serde(rename = "median")]
    Median,
    /// Linear least-squares fit.
    #[serde(rename = "linfit")]
    LinFit,
}

impl FilterKind {
    /// Every filter, in paper B Table 2's order (KF-LF last).
    pub const ALL: [FilterKind; 7] = [
        Self::NAMED[0],
        Self::NAMED[2],
        Self::NAMED[3],
        Self::NAMED[4],
        Self::NAMED[5],
        Self::NAMED[6],
        Self::NAMED[7],
    ];

    /// Every filter that can be named: [`FilterKind::ALL`] and paper B's published PF.
    pub const NAMED: [FilterKind; 8] = [
        FilterKind::Pf,
        FilterKind::PfPaper,
        FilterKind::Kf,
        FilterKind::Fir,
        FilterKind::Avg,
        FilterKind::Median,
        FilterKind::LinFit,
        FilterKind::KfLf,
    ];

    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            FilterKind::Pf => "pf",
            FilterKind::PfPaper => "pf-paper",
            FilterKind::Kf => "kf",
            FilterKind::KfLf => "kf-lf",
            FilterKind::Fir => "fir",
            FilterKind::Avg => "avg",
            FilterKind::Median => "median",
            FilterKind::LinFit => "linfit",
        }
    }
}

impl std::fmt::Display for FilterKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown filter name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown filter `{0}`; allowed: pf, pf-paper, kf, kf-lf, fir, avg, median, linfit")]
pub struct UnknownFilter(pub String);

impl std::str::FromStr for FilterKind {
    type Err = UnknownFilter;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        FilterKind::NAMED
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownFilter(s.to_string()))
    }
}

/// A tracker of `kind` configured by `config` (validate `config` first; out-of-range values
/// are clamped, never a panic).
pub fn build_tracker(kind: FilterKind, config: &TrackingConfig) -> Box<dyn Tracker> {
    use classic::ClassicKind;
    match kind {
        FilterKind::Pf => Box::new(particle_filter::tracker(config)),
        FilterKind::PfPaper => {
            Box::new(particle_filter::tracker(&config.paper_b_particle_filter()))
        }
        FilterKind::Kf => Box::new(kalman::tracker(config)),
        FilterKind::KfLf => Box::new(kf_linfit::tracker(config)),
        FilterKind::Fir => Box::new(classic::tracker(ClassicKind::Fir, "fir", config)),
        FilterKind::Avg => Box::new(classic::tracker(ClassicKind::Average, "avg", config)),
        FilterKind::Median => Box::new(classic::tracker(ClassicKind::Median, "median", config)),
        FilterKind::LinFit => Box::new(classic::tracker(ClassicKind::LinearFit, "linfit", config)),
    }
}

#[cfg(test)]
mod tests;
