//! The classical filters paper B compares the particle filter with (§5.4, Table 2), one axis,
//! each over the last `W = window` measurements `z_{k-W+1} … z_k` (m) at times `t_j` (s).
//! Each first computes a *level* `M` and the time `c` it belongs to:
//!
//! - **FIR** (FIRF): `M = Σ_j h_j z_{k-j} / Σ h_j`, `c = Σ_j h_j t_{k-j} / Σ h_j`, a windowed-sinc
//!   low-pass with `W` taps, `h_j ∝ sinc(2 f_c (j - (W-1)/2)) · (0.54 - 0.46 cos(2πj/(W-1)))`
//!   (Hamming window), `f_c = fir_cutoff` cycles per sample, `Σ h_j = 1` (unit gain at DC);
//!   while fewer than `W` samples exist the taps present are used.
//! - **Moving average** (AVEF): `M = mean(z)`, `c = mean(t)`.
//! - **Median** (MEDF): `M = median(z)`, `c = median(t)`.
//! - **Linear fit** (LF): least squares `z ≈ α + β (t - t_k)` over the window; `ŝ_k = α`, `v̂ = β`.
//!
//! The level of the first three lags: it is the position at `c`, about `(W-1)/2` frames ago
//! (the lag paper B's Fig. 11 shows). With `classic_trend_correction` (the default) the same
//! filter is run a second time over the levels `(c_j, M_j)`, giving `(c', M')`, and (Brown's
//! double smoothing, generalized to uneven time steps) `v̂ = (M - M') / (c - c')`,
//! `ŝ_k = M + v̂ (t_k - c)`: exact on any straight-line track, a bias of about `-a d²` for an
//! acceleration `a` and a delay `d = t_k - c`. Without it `ŝ_k = M` and `v̂` is the linear fit's `β`.
//! Prediction: `x(t) = ŝ_k + v̂ (t - t_k)`. The paper reports filter errors only for these
//! four; the compare table adds their prediction errors.

use super::TrackingConfig;
use super::tracker::{AxisFilter, AxisState, AxisTracker};

/// The last `capacity` samples `(t, z)`, oldest first when iterated. Allocated once.
#[derive(Debug, Clone)]
pub struct Ring {
    t: Vec<f64>,
    z: Vec<f64>,
    head: usize,
    len: usize,
}

impl Ring {
    /// An empty ring for `capacity` (≥ 1) samples.
    pub fn new(capacity: usize) -> Self {
        let n = capacity.max(1);
        Ring {
            t: vec![0.0; n],
            z: vec![0.0; n],
            head: 0,
            len: 0,
        }
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }

    /// Appends a sample, dropping the oldest when full.
    pub fn push(&mut self, t: f64, z: f64) {
        let cap = self.t.len();
        self.t[self.head] = t;
        self.z[self.head] = z;
        self.head = (self.head + 1) % cap;
        self.len = (self.len + 1).min(cap);
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// No sample held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The `i`-th newest sample (0 = newest).
    pub fn newest(&self, i: usize) -> (f64, f64) {
        let cap = self.t.len();
        let k = (self.head + cap - 1 - i % cap) % cap;
        (self.t[k], self.z[k])
    }

    /// Least-squares line `z ≈ α + β (t - t0)` through the samples: `(α, β)`.
    /// One sample (or all at one time): `β = 0`, `α` = the mean.
    pub fn line_fit(&self, t0: f64) -> (f64, f64) {
        let n = self.len;
        if n == 0 {
            return (0.0, 0.0);
        }
        let mut mt = 0.0;
        let mut mz = 0.0;
        for i in 0..n {
            let (t, z) = self.newest(i);
            mt += t - t0;
            mz += z;
        }
        mt /= n as f64;
        mz /= n as f64;
        let mut stt = 0.0;
        let mut stz = 0.0;
        for i in 0..n {
            let (t, z) = self.newest(i);
            let dt = t - t0 - mt;
            stt += dt * dt;
            stz += dt * (z - mz);
        }
        let beta = if stt > 0.0 { stz / stt } else { 0.0 };
        (mz - beta * mt, beta)
    }

    /// The variance of [`line_fit`](Self::line_fit)'s `α` (the line at `t0`) from the
    /// residuals; `None` below 3 samples or with all at one time.
    pub fn fit_variance(&self, t0: f64) -> Option<f64> {
        let n = self.len;
        let (alpha, beta) = self.line_fit(t0);
        let mt = (0..n).map(|i| self.newest(i).0 - t0).sum::<f64>() / n.max(1) as f64;
        let (mut stt, mut sse) = (0.0, 0.0);
        for i in 0..n {
            let (t, z) = self.newest(i);
            stt += (t - t0 - mt).powi(2);
            sse += (z - alpha - beta * (t - t0)).powi(2);
        }
        (n >= 3 && stt > 0.0).then(|| sse / (n - 2) as f64 * (1.0 / n as f64 + mt * mt / stt))
    }
}

/// Which classical filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClassicKind {
    /// Windowed-sinc FIR low-pass.
    Fir,
    /// Moving average.
    Average,
    /// Running median.
    Median,
    /// Linear least-squares fit.
    LinearFit,
}

/// One of the classical window filters on one axis (see the module doc).
#[derive(Debug, Clone)]
pub struct ClassicFilter {
    kind: ClassicKind,
    trend_correction: bool,
    /// The measurements `(t, z)`.
    ring: Ring,
    /// The first stage's levels `(c, M)`.
    levels: Ring,
    taps: Vec<f64>,
    scratch: Vec<f64>,
    t: f64,
    est: AxisState,
}

/// The FIR taps `h_0 … h_{W-1}` (module doc), normalized to sum 1.
pub fn fir_taps(window: usize, cutoff: f64) -> Vec<f64> {
    let w = window.max(1);
    if w == 1 {
        return vec![1.0];
    }
    let centre = (w - 1) as f64 / 2.0;
    let mut h: Vec<f64> = (0..w)
        .map(|j| {
            let x = 2.0 * cutoff * (j as f64 - centre);
            let sinc = if x == 0.0 {
                1.0
            } else {
                (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x)
            };
            let hamming =
                0.54 - 0.46 * (2.0 * std::f64::consts::PI * j as f64 / (w - 1) as f64).cos();
            sinc * hamming
        })
        .collect();
    let sum: f64 = h.iter().sum();
    h.iter_mut().for_each(|v| *v /= sum);
    h
}

impl ClassicFilter {
    /// A filter of `kind` with the window, FIR cut-off and trend correction of `c`.
    pub fn new(kind: ClassicKind, c: &TrackingConfig) -> Self {
        let w = c.window.max(1);
        ClassicFilter {
            kind,
            trend_correction: c.classic_trend_correction,
            ring: Ring::new(w),
            levels: Ring::new(w),
            taps: if kind == ClassicKind::Fir {
                fir_taps(w, c.fir_cutoff)
            } else {
                Vec::new()
            },
            scratch: vec![0.0; w],
            t: 0.0,
            est: AxisState::default(),
        }
    }

    /// The level `(c, M)` of `ring` for this filter kind (module doc); not for `LinearFit`.
    fn level(kind: ClassicKind, taps: &[f64], scratch: &mut [f64], ring: &Ring) -> (f64, f64) {
        let n = ring.len();
        if n == 0 {
            return (0.0, 0.0);
        }
        match kind {
            ClassicKind::Average | ClassicKind::LinearFit => {
                let (mut st, mut sz) = (0.0, 0.0);
                for i in 0..n {
                    let (t, z) = ring.newest(i);
                    st += t;
                    sz += z;
                }
                (st / n as f64, sz / n as f64)
            }
            ClassicKind::Median => {
                for (i, x) in scratch.iter_mut().take(n).enumerate() {
                    *x = ring.newest(i).1;
                }
                let v = &mut scratch[..n];
                let mid = n / 2;
                let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
                let upper = *m;
                // The times are in order already (newest first).
                if n % 2 == 1 {
                    (ring.newest(mid).0, upper)
                } else {
                    // the largest of the lower half
                    let lower = v[..mid].iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    let tc = 0.5 * (ring.newest(mid - 1).0 + ring.newest(mid).0);
                    (tc, 0.5 * (lower + upper))
                }
            }
            ClassicKind::Fir => {
                let (mut st, mut sz, mut norm) = (0.0, 0.0, 0.0);
                for (i, &h) in taps.iter().take(n).enumerate() {
                    let (t, z) = ring.newest(i);
                    st += h * t;
                    sz += h * z;
                    norm += h;
                }
                if norm.abs() > 1e-12 {
                    (st / norm, sz / norm)
                } else {
                    let (t, z) = ring.newest(0);
                    (t, z)
                }
            }
        }
    }

    fn recompute(&mut self) {
        let (alpha, beta) = self.ring.line_fit(self.t);
        if self.kind == ClassicKind::LinearFit {
            self.est = AxisState {
                s: alpha,
                v: beta,
                a: 0.0,
            };
            return;
        }
        let (c1, m1) = Self::level(self.kind, &self.taps, &mut self.scratch, &self.ring);
        self.levels.push(c1, m1);
        let (s, v) = if self.trend_correction {
            let (c2, m2) = Self::level(self.kind, &self.taps, &mut self.scratch, &self.levels);
            let v = if (c1 - c2).abs() > 1e-9 {
                (m1 - m2) / (c1 - c2)
            } else {
                0.0
            };
            (m1 + v * (self.t - c1), v)
        } else {
            (m1, beta)
        };
        self.est = AxisState { s, v, a: 0.0 };
    }
}

impl AxisFilter for ClassicFilter {
    fn init(&mut self, t: f64, z: f64, _r: f64) {
        self.ring.clear();
        self.levels.clear();
        self.ring.push(t, z);
        self.t = t;
        self.recompute();
    }

    fn update(&mut self, t: f64, z: f64, _r: f64) -> bool {
        self.ring.push(t, z);
        self.t = t;
        self.recompute();
        true
    }

    fn estimate(&self) -> (f64, AxisState) {
        (self.t, self.est)
    }
    /// The linear fit's: the variance of the fitted line at the last time, from the
    /// residuals (`σ̂² (1/n + t̄²/Σ(t−t̄)²)`, `σ̂² = Σ res² / (n − 2)`, times after the last);
    /// `None` for the other filters and below 3 samples.
    fn position_variance(&self) -> Option<f64> {
        (self.kind == ClassicKind::LinearFit)
            .then(|| self.ring.fit_variance(self.t))
            .flatten()
    }
}

/// The classical filter `kind` on x, y, z; `name` as in [`super::FilterKind`].
pub fn tracker(
    kind: ClassicKind,
    name: &'static str,
    config: &TrackingConfig,
) -> AxisTracker<ClassicFilter> {
    let f = ClassicFilter::new(kind, config);
    AxisTracker::new(name, [f.clone(), f.clone(), f], config)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(kind: ClassicKind, window: usize, zs: &[f64]) -> AxisState {
        run_with(kind, window, false, zs)
    }

    fn run_with(kind: ClassicKind, window: usize, trend: bool, zs: &[f64]) -> AxisState {
        let c = TrackingConfig {
            window,
            classic_trend_correction: trend,
            ..Default::default()
        };
        let mut f = ClassicFilter::new(kind, &c);
        f.init(0.0, zs[0], 1e-4);
        for (k, &z) in zs.iter().enumerate().skip(1) {
            f.update(k as f64 * 0.1, z, 1e-4);
        }
        f.estimate().1
    }

    #[test]
    fn average_median_and_fit_on_known_windows() {
        let zs = [9.0, 1.0, 2.0, 10.0, 3.0];
        assert_eq!(run(ClassicKind::Average, 3, &zs).s, 5.0);
        assert_eq!(run(ClassicKind::Median, 3, &zs).s, 3.0);
        assert_eq!(run(ClassicKind::Median, 4, &zs).s, 2.5);
        assert_eq!(run(ClassicKind::Median, 5, &zs).s, 3.0);
        // exact line z = 2 + 3 t
        let line: Vec<f64> = (0..8).map(|k| 2.0 + 3.0 * 0.1 * k as f64).collect();
        let e = run(ClassicKind::LinearFit, 5, &line);
        assert!((e.s - line[7]).abs() < 1e-12 && (e.v - 3.0).abs() < 1e-12);
    }

    #[test]
    fn without_trend_correction_the_level_lags_by_half_the_window() {
        // z = t at 10 Hz, window 5: the average is the position 0.2 s ago.
        let line: Vec<f64> = (0..20).map(|k| 0.1 * k as f64).collect();
        let e = run_with(ClassicKind::Average, 5, false, &line);
        assert!((e.s - (1.9 - 0.2)).abs() < 1e-12, "{}", e.s);
        assert!((e.v - 1.0).abs() < 1e-12);
    }

    #[test]
    fn trend_correction_is_exact_on_lines_with_uneven_steps() {
        for kind in [ClassicKind::Fir, ClassicKind::Average, ClassicKind::Median] {
            let c = TrackingConfig {
                window: 7,
                ..Default::default()
            };
            let mut f = ClassicFilter::new(kind, &c);
            let line = |t: f64| 0.3 - 0.12 * t;
            f.init(0.0, line(0.0), 1e-4);
            let mut t = 0.0;
            for k in 0..40 {
                t += 0.02 + 0.03 * ((k * 37) % 5) as f64;
                f.update(t, line(t), 1e-4);
            }
            let e = f.estimate().1;
            assert!(
                (e.s - line(t)).abs() < 1e-12,
                "{kind:?} {} vs {}",
                e.s,
                line(t)
            );
            assert!((e.v + 0.12).abs() < 1e-10, "{kind:?} v = {}", e.v);
        }
    }

    #[test]
    fn median_ignores_a_single_spike() {
        let mut zs = vec![0.5; 20];
        zs[17] = 9.0;
        assert_eq!(run_with(ClassicKind::Median, 7, true, &zs).s, 0.5);
        assert!(run_with(ClassicKind::Average, 7, true, &zs).s > 0.6);
    }

    #[test]
    fn fir_has_unit_dc_gain_and_is_symmetric() {
        let h = fir_taps(15, 0.1);
        assert!((h.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        for j in 0..15 {
            assert!((h[j] - h[14 - j]).abs() < 1e-15);
        }
        assert!(h[7] > h[0]);
        assert_eq!(run(ClassicKind::Fir, 15, &[0.25; 40]).s, 0.25);
    }

    #[test]
    fn ring_keeps_the_newest() {
        let mut r = Ring::new(3);
        for k in 0..5 {
            r.push(k as f64, 10.0 * k as f64);
        }
        assert_eq!(r.len(), 3);
        assert_eq!(r.newest(0), (4.0, 40.0));
        assert_eq!(r.newest(2), (2.0, 20.0));
        r.clear();
        assert!(r.is_empty());
    }
}
