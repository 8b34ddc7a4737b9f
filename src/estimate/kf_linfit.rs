//! KF-LF (paper B §5.5): the Kalman filter's estimate, predicted with a linear fit, one axis.
//!
//! The filtered state is the [`KalmanFilter`](super::kalman::KalmanFilter)'s. The prediction
//! fits a line `ŝ ≈ α + β (t - t_k)` by least squares through the last `W = window` filtered
//! positions `ŝ_{k-W+1} … ŝ_k` and extrapolates it: `x(t) = α + β (t - t_k)`, `v = β`
//! (paper B: "the filter (KF-LF) combined with KF and LF").

use super::TrackingConfig;
use super::classic::Ring;
use super::kalman::KalmanFilter;
use super::tracker::{AxisFilter, AxisState, AxisTracker};

/// KF + linear-fit prediction of one axis.
#[derive(Debug, Clone)]
pub struct KfLinFit {
    kf: KalmanFilter,
    history: Ring,
}

impl KfLinFit {
    /// The Kalman filter of `c` and a history of `c.window` filtered positions.
    pub fn new(c: &TrackingConfig) -> Self {
        KfLinFit {
            kf: KalmanFilter::new(c),
            history: Ring::new(c.window),
        }
    }
}

impl AxisFilter for KfLinFit {
    fn init(&mut self, t: f64, z: f64, r: f64) {
        self.kf.init(t, z, r);
        self.history.clear();
        self.history.push(t, self.kf.estimate().1.s);
    }

    fn update(&mut self, t: f64, z: f64, r: f64) -> bool {
        let ok = self.kf.update(t, z, r);
        self.history.push(t, self.kf.estimate().1.s);
        ok
    }

    fn estimate(&self) -> (f64, AxisState) {
        self.kf.estimate()
    }

    fn predict(&self, t_future: f64) -> AxisState {
        let (t, _) = self.kf.estimate();
        let (alpha, beta) = self.history.line_fit(t);
        AxisState {
            s: alpha + beta * (t_future - t),
            v: beta,
            a: 0.0,
        }
    }
    /// The Kalman filter's (the estimate is its own).
    fn position_variance(&self) -> Option<f64> {
        self.kf.position_variance()
    }
}

/// KF-LF on x, y, z.
pub fn tracker(config: &TrackingConfig) -> AxisTracker<KfLinFit> {
    let f = KfLinFit::new(config);
    AxisTracker::new("kf-lf", [f.clone(), f.clone(), f], config)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prediction_extrapolates_the_filtered_line() {
        let c = TrackingConfig::default();
        let mut f = KfLinFit::new(&c);
        let v = 0.1;
        f.init(0.0, 0.0, c.r);
        for k in 1..300 {
            let t = k as f64 / 30.0;
            f.update(t, v * t, c.r);
        }
        let t = 299.0 / 30.0;
        let p = f.predict(t + 1.0);
        assert!((p.s - v * (t + 1.0)).abs() < 2e-3, "{}", p.s);
        assert!((p.v - v).abs() < 1e-3);
        assert_eq!(p.a, 0.0);
        // The estimate is the Kalman filter's own.
        assert_eq!(f.estimate().1.a, f.kf.estimate().1.a);
    }
}
