//! The [`Tracker`] trait: time-stamped position measurements in, position and velocity
//! at any time out (paper B §4, SPEC §4).
//!
//! Every filter of the crate is a per-axis filter ([`AxisFilter`]) run independently on x,
//! y and z, as paper B does for x and y ("the 6 × 6 transfer matrix … is independently
//! formed with two 3 × 3 transfer matrices"). [`AxisTracker`] wraps three of them with what
//! every filter needs alike:
//!
//! - **the guard**: a measurement with a non-finite value, a non-positive covariance, a
//!   position outside the workspace box or a capture time not after the previous one is
//!   rejected, counted in [`TrackerStats`], and never reaches the filter state;
//! - **variable time steps**: each filter builds its transition from the actual
//!   `dt = t_k - t_{k-1}` between capture times;
//! - **missed frames**: [`Tracker::miss`] only counts (the next update predicts over the
//!   whole gap, `F(dt)` with the larger `dt`);
//! - **loss and re-initialization**: with no accepted measurement for `loss_time_s` the
//!   target is lost ([`Tracker::estimate`] returns `None`) and the next accepted
//!   measurement re-initializes the filter at that measurement.
//!
//! **Latency compensation.** Measurements carry their *capture* time (monotonic clock, s),
//! not their arrival time: a detection that arrives 80 ms late updates the filter at the
//! time the frame was exposed, and the planner asks [`Tracker::predict`] for the state at
//! "now" or at the meeting time, `x(t) = H F(t - t_k) x_k` (paper B eqs. 27–28 with
//! `F^m` replaced by `F(m·dt)`, the same matrix for a constant-acceleration model).

use nalgebra::{Matrix3, Vector3};

use super::TrackingConfig;

/// One measurement: the object's position in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Position (m, base frame).
    pub position: Vector3<f64>,
    /// Measurement covariance (m²); absent = `r` of the configuration on each axis.
    /// The axes are filtered independently: only the diagonal is used.
    pub covariance: Option<Matrix3<f64>>,
}

impl Observation {
    /// A measurement without covariance.
    pub fn at(x: f64, y: f64, z: f64) -> Self {
        Observation {
            position: Vector3::new(x, y, z),
            covariance: None,
        }
    }
}

/// Position and velocity of the target at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackEstimate {
    /// The time the estimate is for (s, same clock as the capture times).
    pub t: f64,
    /// Position (m, base frame).
    pub position: Vector3<f64>,
    /// Velocity (m/s, base frame).
    pub velocity: Vector3<f64>,
}

/// Why a measurement was not used. The tracker's state is unchanged.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Rejection {
    /// A coordinate, the time or the covariance is NaN or infinite.
    #[error("measurement at t = {t} s has a non-finite value (NaN or infinite)")]
    NonFinite {
        /// The capture time as given.
        t: f64,
    },
    /// A covariance diagonal entry is not positive.
    #[error("measurement at t = {t} s has a non-positive variance {variance} m² on axis {axis}")]
    BadCovariance {
        /// The capture time.
        t: f64,
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// The variance given.
        variance: f64,
    },
    /// The position lies outside the workspace box: a wrong detection.
    #[error(
        "measurement at t = {t} s is outside the workspace: axis {axis} = {value} m, allowed {min} to {max} m"
    )]
    OutsideWorkspace {
        /// The capture time.
        t: f64,
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// The coordinate.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// The capture time is not after the previous one.
    #[error("measurement at t = {t} s is not after the previous one at {last} s")]
    NotIncreasing {
        /// The capture time.
        t: f64,
        /// The previous capture time.
        last: f64,
    },
}

/// What happened to an accepted measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Update {
    /// The filter was (re-)initialized at this measurement.
    Initialized,
    /// The filter predicted to the capture time and corrected with the measurement.
    Corrected,
}

/// Counters of a tracker, for logs and tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrackerStats {
    /// Measurements used.
    pub accepted: u64,
    /// Rejected: NaN or infinite value, or bad covariance.
    pub rejected_non_finite: u64,
    /// Rejected: outside the workspace box.
    pub rejected_workspace: u64,
    /// Rejected: capture time not after the previous one.
    pub rejected_time: u64,
    /// Frames reported missed ([`Tracker::miss`]).
    pub missed: u64,
    /// Initializations, the first included.
    pub initializations: u64,
    /// Times an axis filter re-initialized at the measurement in the middle of a track: the
    /// particle weights collapsed (all zero or non-finite), or the particle cloud diverged
    /// (no particle near the measurements for several frames).
    pub filter_resets: u64,
}

impl TrackerStats {
    /// All rejections.
    pub fn rejected(&self) -> u64 {
        self.rejected_non_finite + self.rejected_workspace + self.rejected_time
    }
}

/// A tracker of one object. Object-safe and `Send`: the daemon's estimation thread holds a
/// `Box<dyn Tracker>`. After construction no method allocates.
pub trait Tracker: Send {
    /// Corrects the state with a measurement captured at `t` (s, monotonic clock).
    /// A rejected measurement changes nothing but a counter.
    fn update(&mut self, t: f64, z: &Observation) -> Result<Update, Rejection>;
    /// The frame captured at `t` had no detection: predict only (counts the miss and
    /// declares the target lost once `loss_time_s` has passed).
    fn miss(&mut self, t: f64);
    /// The state at the last accepted measurement; `None` before the first one and while lost.
    fn estimate(&self) -> Option<TrackEstimate>;
    /// The predicted state at `t_future` (may be before the last measurement, too);
    /// `None` when [`estimate`](Tracker::estimate) is `None`.
    fn predict(&self, t_future: f64) -> Option<TrackEstimate>;
    /// Forgets the target (the next measurement initializes).
    fn reset(&mut self);
    /// The counters.
    fn stats(&self) -> TrackerStats;
    /// The filter's short name (`pf`, `kf`, …).
    fn name(&self) -> &'static str;
    /// The covariance of [`estimate`](Tracker::estimate)'s position (m², base frame), where
    /// the filter has one (for recordings and views); `None` while there is no estimate.
    /// Computed on demand (a particle filter's costs a pass over its particles).
    fn position_covariance(&self) -> Option<Matrix3<f64>> {
        None
    }
}

/// The variance of `x` under the normalized weights `w` (`None`: all equal), about its
/// weighted mean: a particle cloud's spread.
pub fn weighted_variance(x: &[f64], w: Option<&[f64]>) -> f64 {
    let n = x.len().max(1) as f64;
    let weight = |i: usize| w.map_or(1.0 / n, |w| w.get(i).copied().unwrap_or(0.0));
    let mean: f64 = x.iter().enumerate().map(|(i, v)| weight(i) * v).sum();
    x.iter()
        .enumerate()
        .map(|(i, v)| weight(i) * (v - mean) * (v - mean))
        .sum()
}

/// The state of one axis: position (m), velocity (m/s), acceleration (m/s²).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisState {
    /// s
    pub s: f64,
    /// v
    pub v: f64,
    /// a
    pub a: f64,
}

impl AxisState {
    /// `F(τ) x` of the constant-acceleration model: `[s + vτ + aτ²/2, v + aτ, a]`.
    pub fn propagated(&self, tau: f64) -> AxisState {
        AxisState {
            s: self.s + self.v * tau + 0.5 * self.a * tau * tau,
            v: self.v + self.a * tau,
            a: self.a,
        }
    }
}

/// A filter of one coordinate over time. Implementations must not allocate after construction.
pub trait AxisFilter: Send {
    /// Starts at measurement `z` (m) with variance `r` (m²) at time `t`.
    fn init(&mut self, t: f64, z: f64, r: f64);
    /// Predicts from the last time to `t` (> last) and corrects with `z`, variance `r`.
    /// Returns `false` when the filter had to re-initialize at `z` (collapse or divergence).
    fn update(&mut self, t: f64, z: f64, r: f64) -> bool;
    /// The estimate at the last update, with its time.
    fn estimate(&self) -> (f64, AxisState);
    /// The prediction at `t_future`; by default `F(t_future - t) x`.
    fn predict(&self, t_future: f64) -> AxisState {
        let (t, x) = self.estimate();
        x.propagated(t_future - t)
    }
    /// The variance of the estimate's position (m²), where the filter has one.
    fn position_variance(&self) -> Option<f64> {
        None
    }
}

/// Three [`AxisFilter`]s behind the guard, the loss timer and the counters (see the module doc).
#[derive(Debug)]
pub struct AxisTracker<A> {
    name: &'static str,
    axes: [A; 3],
    r: f64,
    loss_time_s: f64,
    workspace_min: [f64; 3],
    workspace_max: [f64; 3],
    /// Last accepted capture time.
    last_t: Option<f64>,
    lost: bool,
    stats: TrackerStats,
}

impl<A: AxisFilter> AxisTracker<A> {
    /// Wraps three axis filters; `config` gives R, the loss time and the workspace box.
    pub fn new(name: &'static str, axes: [A; 3], config: &TrackingConfig) -> Self {
        AxisTracker {
            name,
            axes,
            r: config.r,
            loss_time_s: config.loss_time_s,
            workspace_min: config.workspace_min,
            workspace_max: config.workspace_max,
            last_t: None,
            lost: true,
            stats: TrackerStats::default(),
        }
    }

    /// The axis filters (for tests and diagnostics).
    pub fn axes(&self) -> &[A; 3] {
        &self.axes
    }

    fn check(&self, t: f64, z: &Observation) -> Result<[f64; 3], Rejection> {
        if !t.is_finite() || z.position.iter().any(|v| !v.is_finite()) {
            return Err(Rejection::NonFinite { t });
        }
        let mut r = [self.r; 3];
        if let Some(cov) = &z.covariance {
            if cov.iter().any(|v| !v.is_finite()) {
                return Err(Rejection::NonFinite { t });
            }
            for (axis, ri) in r.iter_mut().enumerate() {
                let variance = cov[(axis, axis)];
                if variance <= 0.0 {
                    return Err(Rejection::BadCovariance { t, axis, variance });
                }
                *ri = variance;
            }
        }
        for axis in 0..3 {
            let value = z.position[axis];
            let (min, max) = (self.workspace_min[axis], self.workspace_max[axis]);
            if value < min || value > max {
                return Err(Rejection::OutsideWorkspace {
                    t,
                    axis,
                    value,
                    min,
                    max,
                });
            }
        }
        if let Some(last) = self.last_t
            && t <= last
        {
            return Err(Rejection::NotIncreasing { t, last });
        }
        Ok(r)
    }

    fn count(&mut self, e: &Rejection) {
        match e {
            Rejection::NonFinite { .. } | Rejection::BadCovariance { .. } => {
                self.stats.rejected_non_finite += 1
            }
            Rejection::OutsideWorkspace { .. } => self.stats.rejected_workspace += 1,
            Rejection::NotIncreasing { .. } => self.stats.rejected_time += 1,
        }
    }
}

impl<A: AxisFilter> Tracker for AxisTracker<A> {
    fn update(&mut self, t: f64, z: &Observation) -> Result<Update, Rejection> {
        let r = match self.check(t, z) {
            Ok(r) => r,
            Err(e) => {
                self.count(&e);
                return Err(e);
            }
        };
        self.stats.accepted += 1;
        let expired = self.last_t.is_some_and(|last| t - last > self.loss_time_s);
        let outcome = if self.lost || expired {
            for (axis, f) in self.axes.iter_mut().enumerate() {
                f.init(t, z.position[axis], r[axis]);
            }
            self.stats.initializations += 1;
            self.lost = false;
            Update::Initialized
        } else {
            for (axis, f) in self.axes.iter_mut().enumerate() {
                if !f.update(t, z.position[axis], r[axis]) {
                    self.stats.filter_resets += 1;
                }
            }
            Update::Corrected
        };
        self.last_t = Some(t);
        Ok(outcome)
    }

    fn miss(&mut self, t: f64) {
        self.stats.missed += 1;
        if let Some(last) = self.last_t
            && t.is_finite()
            && t - last > self.loss_time_s
        {
            self.lost = true;
        }
    }

    fn estimate(&self) -> Option<TrackEstimate> {
        if self.lost {
            return None;
        }
        let t = self.last_t?;
        let mut position = Vector3::zeros();
        let mut velocity = Vector3::zeros();
        for (axis, f) in self.axes.iter().enumerate() {
            let (_, x) = f.estimate();
            position[axis] = x.s;
            velocity[axis] = x.v;
        }
        Some(TrackEstimate {
            t,
            position,
            velocity,
        })
    }

    fn predict(&self, t_future: f64) -> Option<TrackEstimate> {
        if self.lost || self.last_t.is_none() || !t_future.is_finite() {
            return None;
        }
        let mut position = Vector3::zeros();
        let mut velocity = Vector3::zeros();
        for (axis, f) in self.axes.iter().enumerate() {
            let x = f.predict(t_future);
            position[axis] = x.s;
            velocity[axis] = x.v;
        }
        Some(TrackEstimate {
            t: t_future,
            position,
            velocity,
        })
    }

    fn reset(&mut self) {
        self.lost = true;
        self.last_t = None;
    }

    fn stats(&self) -> TrackerStats {
        self.stats
    }

    fn name(&self) -> &'static str {
        self.name
    }

    /// The axes are filtered independently: a diagonal of the axes' variances.
    fn position_covariance(&self) -> Option<Matrix3<f64>> {
        if self.lost || self.last_t.is_none() {
            return None;
        }
        let [x, y, z] = &self.axes;
        let d = Vector3::new(
            x.position_variance()?,
            y.position_variance()?,
            z.position_variance()?,
        );
        Some(Matrix3::from_diagonal(&d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An axis filter that just holds the last measurement, recording what reached it.
    #[derive(Default)]
    struct Hold {
        t: f64,
        z: f64,
        inits: u32,
        updates: u32,
    }

    impl AxisFilter for Hold {
        fn init(&mut self, t: f64, z: f64, _r: f64) {
            self.t = t;
            self.z = z;
            self.inits += 1;
        }
        fn update(&mut self, t: f64, z: f64, _r: f64) -> bool {
            self.t = t;
            self.z = z;
            self.updates += 1;
            true
        }
        fn estimate(&self) -> (f64, AxisState) {
            (
                self.t,
                AxisState {
                    s: self.z,
                    v: 1.0,
                    a: 0.0,
                },
            )
        }
    }

    fn tracker() -> AxisTracker<Hold> {
        AxisTracker::new("hold", Default::default(), &TrackingConfig::default())
    }

    #[test]
    fn bad_measurements_are_counted_and_never_reach_the_filter() {
        let mut tr = tracker();
        assert_eq!(
            tr.update(0.0, &Observation::at(0.1, 0.2, 0.0)),
            Ok(Update::Initialized)
        );
        let bad = [
            (0.1, Observation::at(f64::NAN, 0.2, 0.0)),
            (0.1, Observation::at(0.1, f64::INFINITY, 0.0)),
            (f64::NAN, Observation::at(0.1, 0.2, 0.0)),
            (0.1, Observation::at(0.1, 0.2, 7.0)),
            (0.1, Observation::at(-9.0, 0.2, 0.0)),
            (0.0, Observation::at(0.1, 0.2, 0.0)),
            (-1.0, Observation::at(0.1, 0.2, 0.0)),
            (
                0.1,
                Observation {
                    position: Vector3::new(0.1, 0.2, 0.0),
                    covariance: Some(Matrix3::from_diagonal_element(f64::NAN)),
                },
            ),
            (
                0.1,
                Observation {
                    position: Vector3::new(0.1, 0.2, 0.0),
                    covariance: Some(Matrix3::from_diagonal(&Vector3::new(1e-4, 0.0, 1e-4))),
                },
            ),
        ];
        for (t, z) in &bad {
            assert!(tr.update(*t, z).is_err(), "accepted t={t} {z:?}");
        }
        let s = tr.stats();
        assert_eq!(s.rejected_non_finite, 5);
        assert_eq!(s.rejected_workspace, 2);
        assert_eq!(s.rejected_time, 2);
        assert_eq!(s.accepted, 1);
        for f in tr.axes() {
            assert_eq!((f.inits, f.updates), (1, 0));
        }
        let e = tr.estimate().expect("estimate after init");
        assert_eq!(e.position, Vector3::new(0.1, 0.2, 0.0));
        assert_eq!(e.t, 0.0);
    }

    #[test]
    fn loss_then_reinitialization() {
        let mut tr = tracker();
        assert!(tr.estimate().is_none());
        assert!(tr.predict(1.0).is_none());
        tr.update(0.0, &Observation::at(0.0, 0.0, 0.0)).unwrap();
        assert_eq!(
            tr.update(0.5, &Observation::at(0.01, 0.0, 0.0)),
            Ok(Update::Corrected)
        );
        tr.miss(1.0);
        assert!(tr.estimate().is_some(), "0.5 s gap is not a loss");
        tr.miss(1.6);
        assert!(tr.estimate().is_none(), "1.1 s gap is a loss");
        assert_eq!(
            tr.update(1.7, &Observation::at(0.3, 0.0, 0.0)),
            Ok(Update::Initialized)
        );
        // A long gap without miss() calls also re-initializes.
        assert_eq!(
            tr.update(3.0, &Observation::at(0.4, 0.0, 0.0)),
            Ok(Update::Initialized)
        );
        let s = tr.stats();
        assert_eq!((s.initializations, s.missed, s.accepted), (3, 2, 4));
        tr.reset();
        assert!(tr.estimate().is_none());
        assert_eq!(
            tr.update(0.0, &Observation::at(0.4, 0.0, 0.0)),
            Ok(Update::Initialized),
            "after reset the clock may restart"
        );
    }

    #[test]
    fn predict_uses_the_axis_model() {
        let mut tr = tracker();
        tr.update(2.0, &Observation::at(0.1, 0.2, 0.3)).unwrap();
        let p = tr.predict(2.5).unwrap();
        assert_eq!(p.t, 2.5);
        assert!((p.position - Vector3::new(0.6, 0.7, 0.8)).norm() < 1e-12);
        assert_eq!(p.velocity, Vector3::new(1.0, 1.0, 1.0));
    }

    #[test]
    fn propagation_is_the_constant_acceleration_model() {
        let x = AxisState {
            s: 1.0,
            v: 2.0,
            a: 4.0,
        };
        let y = x.propagated(0.5);
        assert_eq!((y.s, y.v, y.a), (1.0 + 1.0 + 0.5, 4.0, 4.0));
    }

    #[test]
    fn a_box_of_tracker_is_send() {
        fn assert_send<T: Send>(_: &T) {}
        let b: Box<dyn Tracker> = Box::new(tracker());
        assert_send(&b);
        assert_eq!(b.name(), "hold");
    }
}
