//! Kalman filter on the particle filter's model (paper B §5.4 "KF", same state model), one axis.
//!
//! State `x = [s, v, a]` (m, m/s, m/s²), covariance `P`. With `dt` the actual time since the
//! previous measurement (s):
//!
//! - predict: `x⁻ = F(dt) x`, `P⁻ = F P Fᵀ + Q(dt)`, `F(dt) = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]]`,
//!   `Q(dt) = diag(q1, q2, q3) · dt/T` (the paper's additive per-component noise, eq. 14, its
//!   variances given per frame period `T`);
//! - correct: `S = H P⁻ Hᵀ + R = P⁻₀₀ + R`, `K = P⁻ Hᵀ / S`, `x = x⁻ + K (z - H x⁻)`,
//!   `P = (I - K H) P⁻ (I - K H)ᵀ + K R Kᵀ` (Joseph form: stays symmetric positive definite).
//!
//! Initialization at the first measurement: `x = [z, 0, 0]`,
//! `P = diag(R, init_velocity_std², init_acceleration_std²)`.
//! For a fixed `dt` the gain converges to the steady state of the discrete algebraic Riccati
//! equation `P⁻ = F (P⁻ - P⁻Hᵀ(HP⁻Hᵀ + R)⁻¹HP⁻) Fᵀ + Q` (tested).

use nalgebra::{Matrix3, RowVector3, Vector3};

use super::TrackingConfig;
use super::tracker::{AxisFilter, AxisState, AxisTracker};

/// `F(dt)` of the constant-acceleration model (paper B eq. 14).
pub fn transition(dt: f64) -> Matrix3<f64> {
    Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0)
}

/// A Kalman filter of one axis (see the module doc).
#[derive(Debug, Clone)]
pub struct KalmanFilter {
    q: [f64; 3],
    frame_period_s: f64,
    p0: [f64; 2],
    t: f64,
    x: Vector3<f64>,
    p: Matrix3<f64>,
    gain: Vector3<f64>,
    prior: Matrix3<f64>,
}

impl KalmanFilter {
    /// A filter with the noise and initial spread of `c`.
    pub fn new(c: &TrackingConfig) -> Self {
        KalmanFilter {
            q: [c.q1, c.q2, c.q3],
            frame_period_s: c.frame_period_s,
            p0: [
                c.init_velocity_std * c.init_velocity_std,
                c.init_acceleration_std * c.init_acceleration_std,
            ],
            t: 0.0,
            x: Vector3::zeros(),
            p: Matrix3::zeros(),
            gain: Vector3::zeros(),
            prior: Matrix3::zeros(),
        }
    }

    /// The gain `K` of the last correction.
    pub fn gain(&self) -> Vector3<f64> {
        self.gain
    }

    /// The predicted covariance `P⁻` of the last correction.
    pub fn prior_covariance(&self) -> Matrix3<f64> {
        self.prior
    }

    /// The posterior covariance `P`.
    pub fn covariance(&self) -> Matrix3<f64> {
        self.p
    }

    /// `Q(dt)`.
    pub fn process_noise(&self, dt: f64) -> Matrix3<f64> {
        let scale = (dt / self.frame_period_s).max(0.0);
        Matrix3::from_diagonal(&Vector3::new(self.q[0], self.q[1], self.q[2]).scale(scale))
    }
}

impl AxisFilter for KalmanFilter {
    fn init(&mut self, t: f64, z: f64, r: f64) {
        self.t = t;
        self.x = Vector3::new(z, 0.0, 0.0);
        self.p = Matrix3::from_diagonal(&Vector3::new(r, self.p0[0], self.p0[1]));
        self.gain = Vector3::zeros();
        self.prior = self.p;
    }

    fn update(&mut self, t: f64, z: f64, r: f64) -> bool {
        let dt = t - self.t;
        let f = transition(dt);
        let x = f * self.x;
        let p = f * self.p * f.transpose() + self.process_noise(dt);
        let s = p[(0, 0)] + r;
        let k = p.column(0) / s;
        let innovation = z - x[0];
        self.x = x + k * innovation;
        let i_kh = Matrix3::identity() - k * RowVector3::new(1.0, 0.0, 0.0);
        self.p = i_kh * p * i_kh.transpose() + k * k.transpose() * r;
        self.gain = k;
        self.prior = p;
        self.t = t;
        true
    }

    fn estimate(&self) -> (f64, AxisState) {
        (
            self.t,
            AxisState {
                s: self.x[0],
                v: self.x[1],
                a: self.x[2],
            },
        )
    }
    fn position_variance(&self) -> Option<f64> {
        Some(self.p[(0, 0)])
    }
}

/// The Kalman filter on x, y, z.
pub fn tracker(config: &TrackingConfig) -> AxisTracker<KalmanFilter> {
    let f = KalmanFilter::new(config);
    AxisTracker::new("kf", [f.clone(), f.clone(), f], config)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steady-state prior covariance by iterating the Riccati recursion from zero, written
    /// out element-wise here (not with the filter's code).
    fn riccati_steady_state(dt: f64, q: [f64; 3], r: f64) -> [[f64; 3]; 3] {
        let f = [[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]];
        let mut p = [[0.0; 3]; 3];
        for _ in 0..200_000 {
            // posterior: P - P[:,0] P[0,:] / (P00 + R)
            let s = p[0][0] + r;
            let mut post = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    post[i][j] = p[i][j] - p[i][0] * p[0][j] / s;
                }
            }
            // prior: F post Fᵀ + Q
            let mut next = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    let mut acc = 0.0;
                    for k in 0..3 {
                        for l in 0..3 {
                            acc += f[i][k] * post[k][l] * f[j][l];
                        }
                    }
                    next[i][j] = acc + if i == j { q[i] } else { 0.0 };
                }
            }
            p = next;
        }
        p
    }

    #[test]
    fn gain_converges_to_the_riccati_steady_state() {
        let c = TrackingConfig::default();
        let dt = c.frame_period_s;
        let mut kf = KalmanFilter::new(&c);
        kf.init(0.0, 0.0, c.r);
        for k in 1..3000 {
            kf.update(k as f64 * dt, 0.0, c.r);
        }
        let p = riccati_steady_state(dt, [c.q1, c.q2, c.q3], c.r);
        let s = p[0][0] + c.r;
        let k_ss = Vector3::new(p[0][0] / s, p[1][0] / s, p[2][0] / s);
        let k = kf.gain();
        for i in 0..3 {
            assert!(
                (k[i] - k_ss[i]).abs() <= 1e-9 * k_ss[i].abs().max(1e-12),
                "K[{i}] = {} vs steady state {}",
                k[i],
                k_ss[i]
            );
        }
        // And the filter's P⁻ satisfies the algebraic Riccati equation itself.
        let pm = kf.prior_covariance();
        let f = transition(dt);
        let h = RowVector3::new(1.0, 0.0, 0.0);
        let post = pm - pm * h.transpose() * h * pm / (pm[(0, 0)] + c.r);
        let residual = f * post * f.transpose() + kf.process_noise(dt) - pm;
        assert!(residual.abs().max() < 1e-12 * pm.abs().max(), "{residual}");
    }

    #[test]
    fn scalar_random_walk_has_the_closed_form_steady_state() {
        // Only q1: the position is a random walk seen with noise R; the steady prior variance
        // solves P² - qP - qR = 0, P = (q + sqrt(q² + 4qR))/2, and K = P/(P + R).
        let c = TrackingConfig {
            q2: 0.0,
            q3: 0.0,
            init_velocity_std: 0.0,
            init_acceleration_std: 0.0,
            ..Default::default()
        };
        let mut kf = KalmanFilter::new(&c);
        kf.init(0.0, 0.0, c.r);
        for k in 1..2000 {
            kf.update(k as f64 * c.frame_period_s, 0.0, c.r);
        }
        let (q, r) = (c.q1, c.r);
        let p = (q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
        let k = p / (p + r);
        assert!((kf.gain()[0] - k).abs() < 1e-12, "{} vs {k}", kf.gain()[0]);
        assert_eq!((kf.gain()[1], kf.gain()[2]), (0.0, 0.0));
    }

    #[test]
    fn covariance_stays_symmetric_with_variable_steps() {
        let c = TrackingConfig::default();
        let mut kf = KalmanFilter::new(&c);
        kf.init(0.0, 0.0, c.r);
        let mut t = 0.0;
        for k in 0..500 {
            t += 0.01 + 0.05 * ((k * 7919) % 13) as f64 / 13.0;
            kf.update(t, 0.001 * k as f64, c.r);
            let p = kf.covariance();
            assert!((p - p.transpose()).abs().max() < 1e-15);
            assert!(p.symmetric_eigenvalues().iter().all(|&e| e > 0.0));
        }
    }
}
