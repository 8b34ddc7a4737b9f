//! Orientation DMP on the unit-quaternion sphere (Ude, Nemec, Petrič, Morimoto 2014,
//! "Orientation in Cartesian space dynamic movement primitives"; SPEC §6).
//!
//! # Equations
//!
//! State: orientation `q` (unit quaternion, base frame) and `η = τ ω` (rad) with
//! `ω` the angular velocity in the base frame (rad/s). With goal `g`, start `q0`:
//!
//! ```text
//! τ η̇ = α (β · 2 log(g ∗ q̄) − η) + f(x)          (Ude eq. 16, cf. paper A eq. 18)
//! τ q̇ = ½ η ∗ q                                   (Ude eq. 17, cf. paper A eq. 19)
//! f(x) = (Σ ψ_i w_i / Σ ψ_i) · x · 2 log(g ∗ q̄0)  (per component, cf. eq. 23)
//! ```
//!
//! `2 log(q)` is the rotation vector (axis × angle, angle in [0, π], the shorter of
//! `q` and `−q`), `q̄` the conjugate, `∗` the quaternion product. The phase,
//! kernels, learning and the guard for components with a near-zero `2 log(g ∗ q̄0)`
//! are those of the position DMP ([`super::dmp`]).
//!
//! # Learning
//!
//! Angular velocity and acceleration of the demo come from the local quadratic fit
//! of [`super::dmp`] applied to the rotation vectors `2 log(q_j ∗ q̄_k)` from each
//! sample to its neighbours within ±10 ms, then
//! `f_target,k = τ² ω̇_k − α (β · 2 log(g ∗ q̄_k) − τ ω_k)` is fitted by locally
//! weighted regression with `s_k = x_k · 2 log(g ∗ q̄0)`.
//!
//! # Integration
//!
//! Classic RK4 on `(q, η)` with `q` as a 4-vector (`q̇ = ½ (η/τ) ∗ q`), the
//! quaternion normalised after each sub-step (a projection back onto the sphere
//! that keeps the fourth order), so every output quaternion has unit norm to
//! rounding (~1e-16). Sub-steps as in [`super::dmp`].
//!
//! The form is invariant to a constant rotation applied on the right, `q(t) ∗ C`:
//! the error `2 log(g C ∗ (q C)‾) = 2 log(g ∗ q̄)` and `ω` are unchanged. This is why
//! the difference-based mode (paper A eq. 24) applies the demonstration's relative
//! rotation `q̂_end ∗ q̂_start‾` (base frame) to the current orientation: the rollout
//! is then exactly the demonstration rotated onto the current orientation.
//! A demonstration must not turn by more than a half turn away from its goal: the
//! error always takes the shorter way.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::dmp::{
    Basis, ForcingTerm, LearnError, MotionConfig, check_times, differentiate, max_substep,
};

/// `2 log(q)`: the rotation vector (rad) of the shorter of `q`, `−q`.
pub fn rotation_vector(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    // nalgebra's angle uses atan2(|v|, |w|) and picks the sign of w, so this is
    // accurate for the milliradian steps between 1 kHz samples.
    q.scaled_axis()
}

/// `exp(r/2)`: the unit quaternion of rotation vector `r` (rad).
pub fn from_rotation_vector(r: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*r)
}

/// An orientation DMP (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct QuaternionDmp {
    config: MotionConfig,
    forcing: ForcingTerm,
    tau_demo: f64,
    demo_start: UnitQuaternion<f64>,
    demo_goal: UnitQuaternion<f64>,
}

/// State of an orientation rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationState {
    /// Orientation.
    pub q: UnitQuaternion<f64>,
    /// `η = τ ω` (rad), base frame.
    pub eta: Vector3<f64>,
}

/// Start, goal and duration of one orientation rollout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationRun {
    /// q0.
    pub start: UnitQuaternion<f64>,
    /// g.
    pub goal: UnitQuaternion<f64>,
    /// τ (s).
    pub tau: f64,
}

impl QuaternionDmp {
    /// Learns from orientations at strictly increasing times (s).
    pub fn learn(
        times: &[f64],
        orientations: &[UnitQuaternion<f64>],
        config: &MotionConfig,
    ) -> Result<QuaternionDmp, LearnError> {
        let tau = check_times(times, orientations.len(), config)?;
        if let Some(i) = orientations
            .iter()
            .position(|q| !q.coords.iter().all(|v| v.is_finite()))
        {
            return Err(LearnError::NonFinite { index: i });
        }
        let n = orientations.len();
        let q0 = orientations[0];
        let g = orientations[n - 1];
        let t0 = times[0];
        let (alpha, beta) = (config.alpha, config.beta);

        let (omega, omega_dot) = differentiate(
            times,
            |k| orientations[k],
            |a, b| rotation_vector(&(b * a.inverse())),
        );
        let errors: Vec<Vector3<f64>> = orientations
            .iter()
            .map(|q| rotation_vector(&(g * q.inverse())))
            .collect();
        let mut lo = errors[0];
        let mut hi = errors[0];
        for e in &errors {
            lo = lo.inf(e);
            hi = hi.sup(e);
        }
        let mut phases = Vec::with_capacity(n);
        let mut targets = Vec::with_capacity(n);
        for k in 0..n {
            phases.push((-config.alpha_x * (times[k] - t0) / tau).exp());
            targets.push(omega_dot[k] * (tau * tau) - (errors[k] * beta - omega[k] * tau) * alpha);
        }
        let basis = Basis::new(config.kernels, config.alpha_x);
        let forcing = ForcingTerm::learn(basis, &phases, &targets, &errors[0], &(hi - lo));
        Ok(QuaternionDmp {
            config: config.clone(),
            forcing,
            tau_demo: tau,
            demo_start: q0,
            demo_goal: g,
        })
    }

    /// The demonstration's duration (s).
    pub fn demo_duration(&self) -> f64 {
        self.tau_demo
    }

    /// The demonstration's first orientation.
    pub fn demo_start(&self) -> UnitQuaternion<f64> {
        self.demo_start
    }

    /// The demonstration's last orientation, the default goal.
    pub fn demo_goal(&self) -> UnitQuaternion<f64> {
        self.demo_goal
    }

    /// Per rotation-vector component: whether the `2 log(g ∗ q̄0)` scaling is used.
    pub fn scaled_components(&self) -> [bool; 3] {
        self.forcing.scaled()
    }

    /// Largest integration sub-step (s) for a rollout of duration `tau`.
    pub fn max_substep(&self, tau: f64) -> f64 {
        max_substep(&self.config, self.forcing.spacing(), tau)
    }

    /// The state at the start of a run: at `q0`, at rest.
    pub fn initial_state(&self, run: &OrientationRun) -> OrientationState {
        OrientationState {
            q: run.start,
            eta: Vector3::zeros(),
        }
    }

    /// `2 log(g ∗ q̄0)` of a run.
    pub fn amplitude(run: &OrientationRun) -> Vector3<f64> {
        rotation_vector(&(run.goal * run.start.inverse()))
    }

    /// Advances `state` from `t` by `h` (s) with one RK4 step; `amplitude` is
    /// [`QuaternionDmp::amplitude`] of the run. Allocates nothing.
    pub fn rk4_step(
        &self,
        run: &OrientationRun,
        amplitude: &Vector3<f64>,
        state: &mut OrientationState,
        t: f64,
        h: f64,
    ) {
        let ax = self.config.alpha_x / run.tau;
        let f0 = self.forcing.eval((-ax * t).exp(), amplitude);
        let fm = self.forcing.eval((-ax * (t + 0.5 * h)).exp(), amplitude);
        let f1 = self.forcing.eval((-ax * (t + h)).exp(), amplitude);
        let (a, b, tau, g) = (self.config.alpha, self.config.beta, run.tau, run.goal);
        let deriv = |q: &Quaternion<f64>, eta: &Vector3<f64>, f: &Vector3<f64>| {
            let unit = UnitQuaternion::new_normalize(*q);
            let e = rotation_vector(&(g * unit.inverse()));
            let dq = Quaternion::from_imag(eta * (0.5 / tau)) * q;
            (dq, ((e * b) - eta) * (a / tau) + f / tau)
        };
        let q = *state.q.quaternion();
        let eta = state.eta;
        let (k1q, k1e) = deriv(&q, &eta, &f0);
        let (k2q, k2e) = deriv(&(q + k1q * (0.5 * h)), &(eta + k1e * (0.5 * h)), &fm);
        let (k3q, k3e) = deriv(&(q + k2q * (0.5 * h)), &(eta + k2e * (0.5 * h)), &fm);
        let (k4q, k4e) = deriv(&(q + k3q * h), &(eta + k3e * h), &f1);
        let q_new = q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
        state.q = UnitQuaternion::new_normalize(q_new);
        state.eta = eta + (k1e + k2e * 2.0 + k3e * 2.0 + k4e) * (h / 6.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::dmp::substeps;
    use crate::motion::synthetic::min_jerk;

    fn demo(
        q0: UnitQuaternion<f64>,
        g: UnitQuaternion<f64>,
    ) -> (Vec<f64>, Vec<UnitQuaternion<f64>>) {
        let times: Vec<f64> = (0..=2000).map(|k| k as f64 * 1e-3).collect();
        let qs = times
            .iter()
            .map(|&t| q0.slerp(&g, min_jerk(t / 2.0)))
            .collect();
        (times, qs)
    }

    fn rollout(dmp: &QuaternionDmp, run: &OrientationRun, dt: f64) -> Vec<UnitQuaternion<f64>> {
        let steps = (run.tau / dt).round() as usize;
        let (n, h) = substeps(dt, dmp.max_substep(run.tau));
        let amp = QuaternionDmp::amplitude(run);
        let mut s = dmp.initial_state(run);
        let mut out = vec![s.q];
        for k in 0..steps {
            for j in 0..n {
                dmp.rk4_step(run, &amp, &mut s, k as f64 * dt + j as f64 * h, h);
            }
            out.push(s.q);
        }
        out
    }

    fn q0() -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.3)
    }

    fn turn() -> UnitQuaternion<f64> {
        // 45° about a tilted axis: two rotation-vector components move, one does not.
        UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.6, 0.8) * std::f64::consts::FRAC_PI_4)
    }

    #[test]
    fn rotation_vector_and_back() {
        let r = Vector3::new(0.3, -0.2, 0.9);
        assert!((rotation_vector(&from_rotation_vector(&r)) - r).norm() < 1e-14);
        // −q is the same rotation: same vector.
        let q = from_rotation_vector(&r);
        let minus = UnitQuaternion::new_unchecked(-q.into_inner());
        assert!((rotation_vector(&minus) - r).norm() < 1e-14);
        // Tiny rotations keep full relative precision.
        let tiny = Vector3::new(1e-9, 2e-9, -3e-9);
        let back = rotation_vector(&from_rotation_vector(&tiny));
        assert!((back - tiny).norm() < 1e-22, "{back}");
    }

    #[test]
    fn reproduces_the_demo_and_stays_unit() {
        let (q0, g) = (q0(), turn() * q0());
        let (t, qs) = demo(q0, g);
        let dmp = QuaternionDmp::learn(&t, &qs, &MotionConfig::default()).unwrap();
        let run = OrientationRun {
            start: q0,
            goal: g,
            tau: 2.0,
        };
        let out = rollout(&dmp, &run, 1e-3);
        assert_eq!(out.len(), qs.len());
        let mse: f64 = out
            .iter()
            .zip(&qs)
            .map(|(a, b)| a.angle_to(b).powi(2))
            .sum::<f64>()
            / qs.len() as f64;
        assert!(mse.sqrt() < 1e-3, "rmse {} rad", mse.sqrt());
        assert!(out[out.len() - 1].angle_to(&g) < 1e-3);
        for q in &out {
            assert!((q.quaternion().norm() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn reaches_other_goals() {
        let (q0, g) = (q0(), turn() * q0());
        let (t, qs) = demo(q0, g);
        let dmp = QuaternionDmp::learn(&t, &qs, &MotionConfig::default()).unwrap();
        assert_eq!(dmp.scaled_components(), [false, true, true]);
        for goal in [
            UnitQuaternion::from_euler_angles(0.4, -0.3, 1.0) * q0,
            UnitQuaternion::from_euler_angles(0.0, 0.0, -0.5) * q0,
            UnitQuaternion::identity(),
        ] {
            let run = OrientationRun {
                start: q0,
                goal,
                tau: 2.0,
            };
            let out = rollout(&dmp, &run, 1e-3);
            let err = out[out.len() - 1].angle_to(&goal);
            assert!(err < 5e-3, "goal {goal}: {err} rad");
        }
    }

    #[test]
    fn right_rotated_start_replays_the_rotated_demo() {
        let (q0, g) = (q0(), turn() * q0());
        let (t, qs) = demo(q0, g);
        let dmp = QuaternionDmp::learn(&t, &qs, &MotionConfig::default()).unwrap();
        // Another start; the demonstrated relative rotation applied in the base frame.
        let start = UnitQuaternion::from_euler_angles(0.2, 0.5, -1.0);
        let c = q0.inverse() * start;
        let run = OrientationRun {
            start,
            goal: g * c,
            tau: 2.0,
        };
        let out = rollout(&dmp, &run, 1e-3);
        let worst = out
            .iter()
            .zip(&qs)
            .map(|(a, b)| a.angle_to(&(b * c)))
            .fold(0.0, f64::max);
        assert!(worst < 2e-3, "{worst} rad");
    }
}
