//! The particle filter of paper B §4 (Algorithm 1), one axis.
//!
//! State per particle `x = [s, v, a]` (m, m/s, m/s²). Per frame, with `dt` the actual time
//! since the previous frame (s):
//!
//! 1. **State update** (eqs. 13–15, 19): `x_i ← F(dt) x_i + q_i`,
//!    `F(dt) = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]]`, `q_i ~ N(0, diag(q1, q2, q3) · dt/T)`
//!    with `T = frame_period_s` the frame period the variances are given for.
//! 2. **Weight update** (eqs. 22–23): `w_i ← w_i · p(z | x_i)`, `d_i = z - H x_i`, `H = [1, 0, 0]`,
//!    with the paper's Gaussian `p ∝ exp(-d²/(2R))` (R a variance, m²; the paper's `R²` is read
//!    as R, SPEC §4) or a heavy-tailed alternative ([`Likelihood`]). Steps 1–2 and the sums of
//!    steps 3–4 are one pass over the particles. Should every weight underflow (a measurement
//!    tens of σ from every particle: `exp(-d²/2R)` is 0 below e^-745), the weights are computed
//!    again as logarithms `ln w_i + ln p(z | x_i)` shifted by their maximum before `exp`, which
//!    cannot all underflow; should they be unusable even then (a NaN state), the filter
//!    re-initializes around `z` instead of producing NaN. **Divergence**: when no particle is
//!    within `divergence_gate_sigma · √R` of the measurement for `divergence_frames` frames in
//!    a row, the cloud has lost the target (a single wrong detection does not do that; a
//!    degenerate cloud heading the wrong way does) and the filter re-initializes at `z`.
//! 3. **Normalization** (eq. 24): `w_i ← w_i / Σ w_j`.
//! 4. **State output** (eq. 26): `x_out = Σ w_i x_i`, taken before resampling (lower variance).
//! 5. **Resampling** (eq. 25) when `ESS = 1/Σ w_i² < ess_threshold · N`: multinomial (the
//!    paper's: N uniform draws, each located in the cumulative weights `c_i = c_{i-1} + w_i` by
//!    binary search, O(N log N)) or systematic (one uniform offset `u_0 ∈ [0, 1/N)`, pointers
//!    `u_0 + j/N`, O(N), lower variance; the default). Systematic resampling is one pass
//!    over the particles without a branch on the weights that goes either way often:
//!    particle `i` is the pick of the pointers `m_{i-1} .. m_i`, `m_i = ⌈N c_i − u_0 N⌉`
//!    (clamped to [0, N]; `systematic_counts`, a block of 256 at a time), so it is copied to
//!    the pointers `m_{i-1}` and `m_{i-1} + 1` with one 16-byte store per array (a later
//!    particle overwrites the second when `i` has one copy; one with more copies, rare once
//!    the ESS is near N, is copied one by one) (`systematic_fill`).
//! 6. **Prediction** (eqs. 27–28): `x_pre = H F(Δt) x_out`, which equals the paper's
//!    `H F(dt)^m x_out` with `m = Δt/dt` for this model.
//!
//! **Marginalized variant** (`pf_variant = "marginalized"`, Rao-Blackwellization: Schön,
//! Gustafsson, Nordlund 2005). Only the position is sampled; given a particle's position
//! history, (v, a) is Gaussian with a mean `m_i` per particle and a covariance `P` that is the
//! same for all particles, so it is tracked exactly by a Kalman filter instead of by samples.
//! Step 1 becomes, with `A_n = [dt, dt²/2]`, `A_l = [[1, dt], [0, 1]]`:
//! `S = A_n P A_nᵀ + q1`, `K = P A_nᵀ / S`, `e_i ~ N(0, S)`, `s_i ← s_i + A_n m_i + e_i`,
//! `m_i ← A_l (m_i + K e_i)`, `P ← A_l (P - K A_n P) A_lᵀ + diag(q2, q3)`; steps 2–6 are
//! unchanged (the likelihood depends on `s` only; `x_out` uses the means `m_i`). It draws one
//! normal number per particle instead of three and its velocity estimate has no sampling
//! noise of its own: the bootstrap filter's velocity and acceleration live in a few hundred
//! ancestors' copies (the process noise rebuilds their spread slowly), which costs it
//! millimetres in 1 s predictions (see the README's benchmark).
//!
//! Initialization (Algorithm 1): particles at the first detection, `s_i ~ N(z, R)`, and,
//! where the paper is silent, `v_i ~ N(0, init_velocity_std²)`, `a_i ~ N(0, init_acceleration_std²)`;
//! weights `1/N`.
//!
//! All buffers are allocated in [`ParticleFilter::new`]; an update allocates nothing (the
//! test `tests/tracking_alloc.rs` counts). Random numbers come from one `SmallRng` per axis
//! seeded from the configuration: the same seed gives the same bits, on every CPU. Normal
//! samples come from the crate's own ziggurat ([`super::ziggurat`]), two from each 64-bit
//! draw of the generator (`Ziggurat::fill32`).
//!
//! **Speed** (issue 16: ≤ 0.5 ms per frame for x and y at N = 32768). A frame streams the
//! particles twice: the pass of steps 1–4 and the resampling pass of step 5 (the estimate of
//! step 4 and the ESS are sums taken in the first). The first runs over blocks of 256
//! particles: the block's normal draws in one tight loop (they stay in the L1 cache), then
//! the state update and the new weights element by element, then the sums with four partial
//! sums per sum (particle `i` of a block adds to partial sum `i mod 4`; they are added up
//! pairwise at the end), so that no addition waits for the previous particle's and the
//! compiler uses SIMD instructions for all three loops. The resampling pass computes a
//! block's pointer counts in one SIMD loop, then copies the block's particles (above). On
//! x86 the whole update is also compiled with AVX2 (256-bit registers, no FMA: the same
//! rounding, the same bits as the SSE2 code; tested) and chosen at run time where the CPU
//! has it; there the sums are written with AVX2 intrinsics, one register per sum's four
//! lanes (`LaneSums::add_groups_avx2`: the compiler vectorized that loop across the sums
//! instead, with shuffles), the same operations lane by lane as the portable loop.

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

use super::tracker::{AxisFilter, AxisState, AxisTracker};
use super::ziggurat::Ziggurat;
use super::{Likelihood, PfVariant, Resampling, TrackingConfig};

/// Parameters of the particle filter, read from [`TrackingConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PfParams {
    /// Particle count N.
    pub particles: usize,
    /// Sample velocity and acceleration (the paper's bootstrap filter) or marginalize them.
    pub variant: PfVariant,
    /// Process noise variances per nominal frame: q1 (m²), q2 ((m/s)²), q3 ((m/s²)²).
    pub q: [f64; 3],
    /// Nominal frame period T (s) the variances are given for.
    pub frame_period_s: f64,
    /// Initial velocity standard deviation (m/s).
    pub init_velocity_std: f64,
    /// Initial acceleration standard deviation (m/s²).
    pub init_acceleration_std: f64,
    /// Resampling scheme.
    pub resampling: Resampling,
    /// Resample when ESS < this · N.
    pub ess_threshold: f64,
    /// Measurement likelihood.
    pub likelihood: Likelihood,
    /// ν of the Student-t likelihood.
    pub student_t_dof: f64,
    /// ε of the mixture likelihood.
    pub outlier_probability: f64,
    /// Width (m) of the mixture's uniform outlier density.
    pub outlier_range_m: f64,
    /// Divergence gate in measurement standard deviations.
    pub divergence_gate_sigma: f64,
    /// Consecutive frames beyond the gate that make the filter re-initialize.
    pub divergence_frames: u32,
}

impl PfParams {
    /// The parameters of a configuration.
    pub fn from_config(c: &TrackingConfig) -> Self {
        PfParams {
            particles: c.particles.max(1),
            variant: c.pf_variant,
            q: [c.q1, c.q2, c.q3],
            frame_period_s: c.frame_period_s,
            init_velocity_std: c.init_velocity_std,
            init_acceleration_std: c.init_acceleration_std,
            resampling: c.resampling,
            ess_threshold: c.ess_threshold,
            likelihood: c.likelihood,
            student_t_dof: c.student_t_dof,
            outlier_probability: c.outlier_probability,
            outlier_range_m: c.outlier_range_m,
            divergence_gate_sigma: c.divergence_gate_sigma,
            divergence_frames: c.divergence_frames,
        }
    }
}

/// The particle filter of one axis (see the module doc).
#[derive(Debug, Clone)]
pub struct ParticleFilter {
    p: PfParams,
    rng: SmallRng,
    /// Normal samples for the process noise (module `ziggurat`).
    zig: Ziggurat,
    s: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    /// The normal draws of one block of the pass: one per particle (marginalized) or three
    /// (bootstrap: the block's position draws, then its velocity and acceleration draws).
    noise: Vec<f64>,
    /// Resampling targets, swapped with `s`, `v`, `a`.
    s2: Vec<f64>,
    v2: Vec<f64>,
    a2: Vec<f64>,
    /// Weights of the last update, normalized (meaningless while `uniform`).
    w: Vec<f64>,
    /// The new, unnormalized weights being computed.
    wn: Vec<f64>,
    /// Cumulative weights (multinomial) and resampling indices.
    cdf: Vec<f64>,
    draws: Vec<f64>,
    idx: Vec<usize>,
    /// All weights equal, 1/N (after initialization or resampling).
    uniform: bool,
    /// Marginalized variant: the covariance `[P_vv, P_va, P_aa]` of (v, a) given a particle's
    /// position history, the same for every particle.
    lin_cov: [f64; 3],
    t: f64,
    est: AxisState,
    ess: f64,
    resamples: u64,
    log_domain_passes: u64,
    /// Consecutive frames with no particle within the divergence gate.
    far_frames: u32,
}

/// Sums over the particles of one weighting pass.
#[derive(Debug, Clone, Copy)]
struct Sums {
    w: f64,
    w2: f64,
    ws: f64,
    wv: f64,
    wa: f64,
    /// Smallest squared distance `(z - s_i)²` (m²).
    d2_min: f64,
}

impl Default for Sums {
    fn default() -> Self {
        Sums {
            w: 0.0,
            w2: 0.0,
            ws: 0.0,
            wv: 0.0,
            wa: 0.0,
            d2_min: f64::INFINITY,
        }
    }
}

impl Sums {
    #[inline(always)]
    fn add(&mut self, w: f64, s: f64, v: f64, a: f64) {
        self.w += w;
        self.w2 += w * w;
        self.ws += w * s;
        self.wv += w * v;
        self.wa += w * a;
    }

    /// Usable for normalization: positive, finite, not so small that 1/Σw overflows.
    fn usable(&self) -> bool {
        self.w.is_finite() && self.w > 1e-290 && self.ws.is_finite()
    }
}

/// Particles per block of the pass: their normal draws (at most 3 · 256 · 8 B = 6 KB) are
/// drawn just before the block is updated and read from the L1 cache.
const BLOCK: usize = 256;

/// Accumulator lanes of the pass: particle `i` of a block adds to lane `i mod LANES`.
const LANES: usize = 4;

/// The sums of one pass, one partial sum per lane.
#[derive(Debug, Clone, Copy)]
struct LaneSums {
    w: [f64; LANES],
    w2: [f64; LANES],
    ws: [f64; LANES],
    wv: [f64; LANES],
    wa: [f64; LANES],
    d2_min: [f64; LANES],
}

impl LaneSums {
    fn new() -> Self {
        LaneSums {
            w: [0.0; LANES],
            w2: [0.0; LANES],
            ws: [0.0; LANES],
            wv: [0.0; LANES],
            wa: [0.0; LANES],
            d2_min: [f64::INFINITY; LANES],
        }
    }

    #[inline(always)]
    fn add(&mut self, lane: usize, w: f64, s: f64, v: f64, a: f64, d2: f64) {
        self.w[lane] += w;
        self.w2[lane] += w * w;
        self.ws[lane] += w * s;
        self.wv[lane] += w * v;
        self.wa[lane] += w * a;
        // (a NaN distance is skipped, as f64::min skips it)
        if d2 < self.d2_min[lane] {
            self.d2_min[lane] = d2;
        }
    }

    /// [`LaneSums::add`] of the particles of a block in groups of [`LANES`] (particle `k` of
    /// a group into lane `k`; a remainder of fewer is left out), each sum's lanes in one
    /// 256-bit register: lane by lane the same operations in the same order as `add` (the
    /// compiler, left to itself, put different sums of one particle into a register and
    /// moved the lanes around). `_mm256_min_pd(d², m)` is `d² < m ? d² : m`, `add`'s rule.
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2")]
    fn add_groups_avx2(&mut self, z: f64, s: &[f64], v: &[f64], a: &[f64], w: &[f64]) {
        #[cfg(target_arch = "x86")]
        use std::arch::x86::*;
        #[cfg(target_arch = "x86_64")]
        use std::arch::x86_64::*;
        let load = |x: &[f64]| {
            let x: &[f64; LANES] = x.try_into().expect("a group of LANES");
            // SAFETY: 4 readable f64 (`loadu`: no alignment needed).
            unsafe { _mm256_loadu_pd(x.as_ptr()) }
        };
        let store = |x: &mut [f64; LANES], r: __m256d| {
            // SAFETY: 4 writable f64.
            unsafe { _mm256_storeu_pd(x.as_mut_ptr(), r) }
        };
        let (mut sw, mut sw2, mut sws) = (load(&self.w), load(&self.w2), load(&self.ws));
        let (mut swv, mut swa, mut smin) = (load(&self.wv), load(&self.wa), load(&self.d2_min));
        let zz = _mm256_set1_pd(z);
        let groups = s
            .chunks_exact(LANES)
            .zip(v.chunks_exact(LANES))
            .zip(a.chunks_exact(LANES))
            .zip(w.chunks_exact(LANES));
        for (((s, v), a), w) in groups {
            let (s, v, a, w) = (load(s), load(v), load(a), load(w));
            sw = _mm256_add_pd(sw, w);
            sw2 = _mm256_add_pd(sw2, _mm256_mul_pd(w, w));
            sws = _mm256_add_pd(sws, _mm256_mul_pd(w, s));
            swv = _mm256_add_pd(swv, _mm256_mul_pd(w, v));
            swa = _mm256_add_pd(swa, _mm256_mul_pd(w, a));
            let d = _mm256_sub_pd(zz, s);
            smin = _mm256_min_pd(_mm256_mul_pd(d, d), smin);
        }
        store(&mut self.w, sw);
        store(&mut self.w2, sw2);
        store(&mut self.ws, sws);
        store(&mut self.wv, swv);
        store(&mut self.wa, swa);
        store(&mut self.d2_min, smin);
    }

    /// The lanes added up, pairwise.
    fn total(&self) -> Sums {
        let sum = |x: [f64; LANES]| (x[0] + x[1]) + (x[2] + x[3]);
        Sums {
            w: sum(self.w),
            w2: sum(self.w2),
            ws: sum(self.ws),
            wv: sum(self.wv),
            wa: sum(self.wa),
            d2_min: self.d2_min.iter().copied().fold(f64::INFINITY, f64::min),
        }
    }
}

/// One block of the pass: its particles, their weights and normal draws (all as long as the
/// block, the draws `D` times as long).
struct Block<'a> {
    noise: &'a [f64],
    s: &'a mut [f64],
    v: &'a mut [f64],
    a: &'a mut [f64],
    wn: &'a mut [f64],
    w: &'a [f64],
}

impl Block<'_> {
    /// State update, weights and sums of every particle of the block, in two loops that the
    /// compiler turns into SIMD instructions: the state update and the new weights (element
    /// by element), then the sums, [`LANES`] particles at a time into the lanes (the block is
    /// in the L1 cache by then; `AVX2`: [`LaneSums::add_groups_avx2`], the same bits).
    #[inline(always)]
    fn run<const D: usize, const UNIFORM: bool, const AVX2: bool>(
        self,
        z: f64,
        lik: impl Fn(f64) -> f64 + Copy,
        step: impl Fn(&mut f64, &mut f64, &mut f64, [f64; 3]) + Copy,
        lanes: &mut LaneSums,
    ) {
        let len = self.s.len();
        let (s, v, a, wn, w) = (self.s, self.v, self.a, self.wn, self.w);
        // The D rows of the block's draws (D = 1: the one row three times, two unused).
        let row = |d: usize| &self.noise[(d % D) * len..][..len];
        let draws = row(0).iter().zip(row(1)).zip(row(2));
        let particles = s.iter_mut().zip(v.iter_mut()).zip(a.iter_mut());
        for (((((s, v), a), wn), &w), ((&n0, &n1), &n2)) in
            particles.zip(wn.iter_mut()).zip(w).zip(draws)
        {
            step(s, v, a, [n0, n1, n2]);
            let d = z - *s;
            let l = lik(d * d);
            *wn = if UNIFORM { l } else { l * w };
        }
        let mut acc = *lanes;
        let (s, v, a, wn) = (&s[..len], &v[..len], &a[..len], &wn[..len]);
        let groups = s
            .chunks_exact(LANES)
            .zip(v.chunks_exact(LANES))
            .zip(a.chunks_exact(LANES))
            .zip(wn.chunks_exact(LANES));
        if AVX2 {
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            // SAFETY: AVX2 is true only below `update_avx2`, which runs where the CPU has AVX2.
            unsafe {
                acc.add_groups_avx2(z, s, v, a, wn)
            };
        } else {
            for (((s, v), a), wn) in groups {
                for k in 0..LANES {
                    let d = z - s[k];
                    acc.add(k, wn[k], s[k], v[k], a[k], d * d);
                }
            }
        }
        for i in len - len % LANES..len {
            let d = z - s[i];
            acc.add(0, wn[i], s[i], v[i], a[i], d * d);
        }
        *lanes = acc;
    }
}

/// The likelihood `p(z | s)` up to a constant factor, as a function of `d² = (z - s)²`: in
/// linear form in the fast pass (no shift: it can underflow) and as a logarithm.
#[derive(Debug, Clone, Copy)]
enum Lik {
    /// `exp(c d²)`, c = -1/(2R)
    Gaussian { c: f64 },
    /// `(1 + d²/(νR))^-k`, k = (ν+1)/2 an integer (no transcendental function)
    StudentTInt { c: f64, k: i32 },
    /// `(1 + d²/(νR))^-k`
    StudentT { c: f64, k: f64 },
    /// `exp(c d²) + b` with `b = ε/W · sqrt(2πR)/(1-ε)` (the Gaussian's factor divided out)
    Mixture { c: f64, b: f64 },
}

impl Lik {
    fn new(p: &PfParams, r: f64) -> Lik {
        let c = -0.5 / r;
        match p.likelihood {
            Likelihood::Gaussian => Lik::Gaussian { c },
            Likelihood::StudentT => {
                let nu = p.student_t_dof;
                let k = 0.5 * (nu + 1.0);
                let c = 1.0 / (nu * r);
                if k.fract() == 0.0 && (1.0..=8.0).contains(&k) {
                    Lik::StudentTInt { c, k: k as i32 }
                } else {
                    Lik::StudentT { c, k }
                }
            }
            Likelihood::Mixture => {
                let eps = p.outlier_probability;
                if eps > 0.0 {
                    let b = eps / p.outlier_range_m * (2.0 * std::f64::consts::PI * r).sqrt()
                        / (1.0 - eps);
                    Lik::Mixture { c, b }
                } else {
                    Lik::Gaussian { c }
                }
            }
        }
    }

    fn ln(&self, d2: f64) -> f64 {
        match *self {
            Lik::Gaussian { c } => c * d2,
            Lik::StudentTInt { c, k } => -f64::from(k) * (c * d2).ln_1p(),
            Lik::StudentT { c, k } => -k * (c * d2).ln_1p(),
            Lik::Mixture { c, b } => {
                // ln(e^g + b) without overflow or underflow
                let (g, lb) = (c * d2, b.ln());
                let (hi, lo) = if g > lb { (g, lb) } else { (lb, g) };
                hi + (lo - hi).exp().ln_1p()
            }
        }
    }
}

impl ParticleFilter {
    /// Allocates every buffer for `params.particles` particles.
    pub fn new(params: PfParams, seed: u64) -> Self {
        let n = params.particles.max(1);
        let buf = || vec![0.0; n];
        let multinomial = params.resampling == Resampling::Multinomial;
        ParticleFilter {
            p: PfParams {
                particles: n,
                ..params
            },
            rng: SmallRng::seed_from_u64(seed),
            zig: Ziggurat::new(),
            noise: vec![0.0; 3 * BLOCK],
            s: buf(),
            v: buf(),
            a: buf(),
            s2: buf(),
            v2: buf(),
            a2: buf(),
            w: buf(),
            wn: buf(),
            cdf: if multinomial { buf() } else { Vec::new() },
            draws: if multinomial { buf() } else { Vec::new() },
            idx: if multinomial { vec![0; n] } else { Vec::new() },
            uniform: true,
            lin_cov: [0.0; 3],
            t: 0.0,
            est: AxisState::default(),
            ess: n as f64,
            resamples: 0,
            log_domain_passes: 0,
            far_frames: 0,
        }
    }

    /// The marginalized variant's shared covariance `[P_vv, P_va, P_aa]` of (v, a).
    pub fn linear_covariance(&self) -> [f64; 3] {
        self.lin_cov
    }

    /// Particle positions, velocities and accelerations (the marginalized variant: the
    /// particles' conditional means of velocity and acceleration).
    pub fn particles(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.s, &self.v, &self.a)
    }

    /// Normalized weights of the last update; `None` when they are all `1/N` (after
    /// initialization or resampling).
    pub fn weights(&self) -> Option<&[f64]> {
        (!self.uniform).then_some(&self.w[..])
    }

    /// Effective sample size `1/Σw²` of the last update, before resampling.
    pub fn ess(&self) -> f64 {
        self.ess
    }

    /// Resampling steps done.
    pub fn resamples(&self) -> u64 {
        self.resamples
    }

    /// Updates whose weights underflowed in the fast pass and were recomputed as
    /// logarithms shifted by their maximum.
    pub fn log_domain_passes(&self) -> u64 {
        self.log_domain_passes
    }

    /// One pass: `x_i ← F(dt) x_i + noise` (eq. 19) and the new weight `w_i · p(z | x_i)`
    /// (eqs. 22–23) into `wn`, without shift (fast; may underflow, checked by the caller).
    #[inline(always)]
    fn propagate_and_weigh<const AVX2: bool>(&mut self, dt: f64, z: f64, lik: Lik) -> Sums {
        // One monomorphized loop per likelihood: no per-particle dispatch.
        match lik {
            Lik::Gaussian { c } => self.pass::<AVX2>(dt, z, move |d2| (c * d2).exp()),
            Lik::StudentTInt { c, k: 2 } => self.pass::<AVX2>(dt, z, move |d2| {
                let x = 1.0 + c * d2;
                1.0 / (x * x)
            }),
            Lik::StudentTInt { c, k } => {
                self.pass::<AVX2>(dt, z, move |d2| (1.0 + c * d2).powi(-k))
            }
            Lik::StudentT { c, k } => {
                self.pass::<AVX2>(dt, z, move |d2| (-k * (c * d2).ln_1p()).exp())
            }
            Lik::Mixture { c, b } => self.pass::<AVX2>(dt, z, move |d2| (c * d2).exp() + b),
        }
    }

    /// The pass over the particles in blocks of [`BLOCK`]: the block's normal draws into
    /// `noise` ([`Ziggurat::fill32`], so they stay in the L1 cache), then for each particle of
    /// the block the state update, the new weight and its terms of the sums, in groups of
    /// [`LANES`] particles with one accumulator per lane (no dependency from one particle to
    /// the next: the compiler keeps the lanes in SIMD registers). The random stream is that
    /// of one draw per particle (bootstrap: per block, the position draws of its particles,
    /// then the velocity draws, then the acceleration draws).
    #[inline(always)]
    fn pass<const AVX2: bool>(&mut self, dt: f64, z: f64, lik: impl Fn(f64) -> f64 + Copy) -> Sums {
        let scale = (dt / self.p.frame_period_s).max(0.0);
        match self.p.variant {
            PfVariant::Marginalized => {
                let (an, k, sd) = self.marginal_step(dt, scale);
                let step = move |s: &mut f64, v: &mut f64, a: &mut f64, n: [f64; 3]| {
                    let e = sd * n[0];
                    *s += an[0] * *v + an[1] * *a + e;
                    let va = *a + k[1] * e;
                    *v += k[0] * e + dt * va;
                    *a = va;
                };
                self.pass_with::<1, AVX2>(z, lik, step)
            }
            PfVariant::Bootstrap => {
                let [sd1, sd2, sd3] = self.p.q.map(|q| (q * scale).sqrt());
                let half_dt2 = 0.5 * dt * dt;
                let step = move |s: &mut f64, v: &mut f64, a: &mut f64, n: [f64; 3]| {
                    *s += *v * dt + *a * half_dt2 + sd1 * n[0];
                    *v += *a * dt + sd2 * n[1];
                    *a += sd3 * n[2];
                };
                self.pass_with::<3, AVX2>(z, lik, step)
            }
        }
    }

    /// [`ParticleFilter::pass`] with `D` normal draws per particle and the state update
    /// `step(s, v, a, draws)`, one loop for uniform prior weights and one for uneven ones.
    #[inline(always)]
    fn pass_with<const D: usize, const AVX2: bool>(
        &mut self,
        z: f64,
        lik: impl Fn(f64) -> f64 + Copy,
        step: impl Fn(&mut f64, &mut f64, &mut f64, [f64; 3]) + Copy,
    ) -> Sums {
        if self.uniform {
            self.blocks::<D, true, AVX2>(z, lik, step)
        } else {
            self.blocks::<D, false, AVX2>(z, lik, step)
        }
    }

    #[inline(always)]
    fn blocks<const D: usize, const UNIFORM: bool, const AVX2: bool>(
        &mut self,
        z: f64,
        lik: impl Fn(f64) -> f64 + Copy,
        step: impl Fn(&mut f64, &mut f64, &mut f64, [f64; 3]) + Copy,
    ) -> Sums {
        let n = self.p.particles;
        let mut lanes = LaneSums::new();
        let mut start = 0;
        while start < n {
            let len = BLOCK.min(n - start);
            let noise = &mut self.noise[..D * len];
            self.zig.fill32(&mut self.rng, noise);
            Block {
                noise: &self.noise[..D * len],
                s: &mut self.s[start..][..len],
                v: &mut self.v[start..][..len],
                a: &mut self.a[start..][..len],
                wn: &mut self.wn[start..][..len],
                w: &self.w[start..][..len],
            }
            .run::<D, UNIFORM, AVX2>(z, lik, step, &mut lanes);
            start += len;
        }
        lanes.total()
    }

    /// [`AxisFilter::update`] compiled for the target's baseline (x86-64: SSE2).
    #[inline(always)]
    fn update_portable(&mut self, t: f64, z: f64, r: f64) -> bool {
        self.update_with::<false>(t, z, r)
    }

    /// [`AxisFilter::update`]; `AVX2`: the pass's sums with AVX2 instructions
    /// ([`LaneSums::add_groups_avx2`]; only where the CPU has them).
    #[inline(always)]
    fn update_with<const AVX2: bool>(&mut self, t: f64, z: f64, r: f64) -> bool {
        let dt = t - self.t;
        let lik = Lik::new(&self.p, r);
        let mut sums = self.propagate_and_weigh::<AVX2>(dt, z, lik);
        if !sums.usable() {
            sums = self.weigh_log_domain(z, lik);
        }
        if !sums.usable() {
            self.init(t, z, r);
            return false;
        }
        let gate = self.p.divergence_gate_sigma;
        if sums.d2_min > gate * gate * r {
            self.far_frames += 1;
            if self.far_frames >= self.p.divergence_frames {
                self.init(t, z, r);
                return false;
            }
        } else {
            self.far_frames = 0;
        }
        std::mem::swap(&mut self.w, &mut self.wn);
        let inv = 1.0 / sums.w;
        self.est = AxisState {
            s: sums.ws * inv,
            v: sums.wv * inv,
            a: sums.wa * inv,
        };
        self.ess = sums.w * sums.w / sums.w2;
        self.t = t;
        let n = self.p.particles as f64;
        if self.p.ess_threshold >= 1.0 || self.ess < self.p.ess_threshold * n {
            self.resample(sums.w);
        } else {
            self.w.iter_mut().for_each(|w| *w *= inv);
            self.uniform = false;
        }
        true
    }

    /// [`ParticleFilter::update_portable`] compiled with AVX2 as well, chosen at run time
    /// where the CPU has it: the pass's lanes fill 256-bit registers. No FMA (the compiler
    /// does not contract a multiply and an add unless told to, and AVX2 does not tell it):
    /// every operation rounds as in the portable code, so both give the same bits (tested).
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    #[target_feature(enable = "avx2")]
    fn update_avx2(&mut self, t: f64, z: f64, r: f64) -> bool {
        self.update_with::<true>(t, z, r)
    }

    /// The marginalized variant's shared quantities for a step of `dt` (module doc):
    /// `A_n`, the gain `K` and the standard deviation `√S` of the position innovation;
    /// updates the shared covariance `P`.
    fn marginal_step(&mut self, dt: f64, scale: f64) -> ([f64; 2], [f64; 2], f64) {
        let [q1, q2, q3] = self.p.q.map(|q| q * scale);
        let [p00, p01, p11] = self.lin_cov;
        let an = [dt, 0.5 * dt * dt];
        // P A_nᵀ, S = A_n P A_nᵀ + q1, K = P A_nᵀ / S
        let pa = [p00 * an[0] + p01 * an[1], p01 * an[0] + p11 * an[1]];
        let s_var = an[0] * pa[0] + an[1] * pa[1] + q1;
        let (k, sd) = if s_var > 1e-300 {
            ([pa[0] / s_var, pa[1] / s_var], s_var.sqrt())
        } else {
            ([0.0, 0.0], 0.0)
        };
        // P ← P - K (A_n P), then P ← A_l P A_lᵀ + diag(q2, q3), A_l = [[1, dt], [0, 1]]
        let (c00, c01, c11) = (p00 - k[0] * pa[0], p01 - k[0] * pa[1], p11 - k[1] * pa[1]);
        self.lin_cov = [
            c00 + 2.0 * dt * c01 + dt * dt * c11 + q2,
            c01 + dt * c11,
            c11 + q3,
        ];
        (an, k, sd)
    }

    /// The weights again, as `ln w_i + ln p(z | x_i)` shifted by their maximum before `exp`:
    /// they cannot all underflow (the particles are already propagated).
    fn weigh_log_domain(&mut self, z: f64, lik: Lik) -> Sums {
        self.log_domain_passes += 1;
        let uniform = self.uniform;
        let mut max = f64::NEG_INFINITY;
        let mut d2_min = f64::INFINITY;
        for ((wn, &w), &s) in self.wn.iter_mut().zip(&self.w).zip(&self.s) {
            let d = z - s;
            d2_min = d2_min.min(d * d);
            let prior = if uniform { 0.0 } else { w.ln() };
            *wn = prior + lik.ln(d * d);
            max = max.max(*wn);
        }
        let mut sums = Sums {
            d2_min,
            ..Sums::default()
        };
        if !max.is_finite() {
            return sums;
        }
        for (((wn, &s), &v), &a) in self.wn.iter_mut().zip(&self.s).zip(&self.v).zip(&self.a) {
            *wn = (*wn - max).exp();
            sums.add(*wn, s, v, a);
        }
        sums
    }

    #[inline(always)]
    fn resample(&mut self, total: f64) {
        let (s, v, a) = (&self.s[..], &self.v[..], &self.a[..]);
        let (s2, v2, a2) = (&mut self.s2[..], &mut self.v2[..], &mut self.a2[..]);
        match self.p.resampling {
            Resampling::Systematic => {
                // The picks of `systematic_indices` (tested equal), copied as they are found.
                let u0: f64 = self.rng.random::<f64>();
                systematic_fill(&self.w, total, u0, [s, v, a], [s2, v2, a2]);
            }
            Resampling::Multinomial => {
                let mut c = 0.0;
                for (ci, &w) in self.cdf.iter_mut().zip(&self.w) {
                    c += w;
                    *ci = c;
                }
                for d in self.draws.iter_mut() {
                    *d = self.rng.random::<f64>() * c;
                }
                multinomial_indices(&self.cdf, &self.draws, &mut self.idx);
                for (((&i, s2), v2), a2) in self
                    .idx
                    .iter()
                    .zip(s2.iter_mut())
                    .zip(v2.iter_mut())
                    .zip(a2.iter_mut())
                {
                    // The indices come from the search: always < N.
                    *s2 = s[i];
                    *v2 = v[i];
                    *a2 = a[i];
                }
            }
        }
        std::mem::swap(&mut self.s, &mut self.s2);
        std::mem::swap(&mut self.v, &mut self.v2);
        std::mem::swap(&mut self.a, &mut self.a2);
        self.uniform = true;
        self.resamples += 1;
    }
}

/// Systematic resampling of `out.len()` particles: pointers `u_j = (u0 + j) · total/N`
/// (`u0 ∈ [0, 1)`, `total = Σ weights`) and for each the index `i` with
/// `c_{i-1} ≤ u_j < c_i` in the cumulative weights (the first `i` with `c_i > u_j`, as
/// [`multinomial_indices`] finds it); a rounding shortfall at the end maps to the last particle.
/// Computed without a data-dependent branch: each particle `i` is marked at the first pointer
/// of its copies `m_{i-1}` ([`systematic_counts`]; a later particle with no copies
/// overwrites the mark at the same place), and the running maximum of the marks over the
/// pointers gives every pointer `j` the first `i` with `m_i > j`, or the last particle when
/// rounding leaves `m_{N-1} ≤ j`. (The reference that the filter's [`systematic_fill`] is
/// tested against.)
pub fn systematic_indices(weights: &[f64], total: f64, u0: f64, out: &mut [usize]) {
    let n = out.len();
    out.fill(0);
    systematic_counts(weights, total, u0, n, |first, mut from, m| {
        for (i, &to) in (first..).zip(m) {
            if let Some(o) = out.get_mut(from) {
                *o = i;
            }
            from = to;
        }
    });
    let mut r = 0;
    for o in out.iter_mut() {
        r = r.max(*o);
        *o = r;
    }
}

/// The pointer counts `m_i = #{j < n : u_j < c_i} = clamp(⌈c_i · N/total − u0⌉, 0, N)` of
/// the particles, for `n` pointers: particle `i` is the pick of pointers `m_{i-1} .. m_i`
/// (`m_{-1} = 0`; non-decreasing, `m_{N-1} < n` only by rounding). Computed [`BLOCK`]
/// particles at a time into a buffer (one loop that the compiler turns into SIMD
/// instructions), handed to `f(first particle of the block, m_{first-1}, the block's m_i)`.
#[inline(always)]
fn systematic_counts(
    weights: &[f64],
    total: f64,
    u0: f64,
    n: usize,
    mut f: impl FnMut(usize, usize, &[usize]),
) {
    // Adding 2⁵² rounds a number in [0, 2⁵¹) to an integer, found in the low mantissa bits.
    const ROUND: f64 = 4_503_599_627_370_496.0;
    let (scale, nf) = (n as f64 / total, n as f64);
    // ⌈c · N/total − u0⌉ for the cumulative weight c, clamped to [0, N]: the nearest
    // integer r of y, plus one when r < y.
    let count = |c: f64| {
        let y = (c * scale - u0).max(0.0).min(nf);
        let big = y + ROUND;
        let r = (big.to_bits() - ROUND.to_bits()) as usize;
        r + usize::from(big - ROUND < y)
    };
    let mut m = [0; BLOCK];
    // The cumulative weights four at a time, `c + w0`, `c + (w0 + w1)`, …: one addition per
    // four weights depends on the previous group (a running sum waits for each addition
    // in turn), and they still never decrease. (BLOCK is a multiple of 4: the groups are
    // those of the whole array, the last block's remainder its remainder.)
    let mut c = 0.0;
    let mut from = 0;
    for (b, block) in weights.chunks(BLOCK).enumerate() {
        let m = &mut m[..block.len()];
        let groups = block.chunks_exact(4);
        let rest = groups.remainder();
        for (w, m) in groups.zip(m.chunks_exact_mut(4)) {
            let t1 = w[0] + w[1];
            let t2 = t1 + w[2];
            let t3 = t2 + w[3];
            m.copy_from_slice(&[c + w[0], c + t1, c + t2, c + t3].map(count));
            c += t3;
        }
        let tail = block.len() - rest.len();
        for (&w, m) in rest.iter().zip(&mut m[tail..]) {
            c += w;
            *m = count(c);
        }
        f(b * BLOCK, from, m);
        from = m.last().copied().unwrap_or(from);
    }
}

/// Copies of a particle that [`systematic_fill`] writes with one store per array: after the
/// first frames nearly every particle has at most two (the default filter's ESS stays near N).
const COPIES: usize = 2;

/// `pair = [x, x]` with one 16-byte store (left to itself, the compiler makes two 8-byte
/// stores of it, and the resampling step is bound by its stores).
#[inline(always)]
fn store_pair(pair: &mut [f64], x: f64) {
    #[cfg(target_arch = "x86_64")]
    if let Ok(pair) = <&mut [f64; 2]>::try_from(&mut *pair) {
        use std::arch::x86_64::{_mm_set1_pd, _mm_storeu_pd};
        // SAFETY: `pair` is 16 writable bytes (`storeu`: no alignment needed); SSE2, all
        // that these two need, is part of x86-64.
        unsafe { _mm_storeu_pd(pair.as_mut_ptr(), _mm_set1_pd(x)) };
        return;
    }
    pair.fill(x);
}

/// [`systematic_indices`] fused with the copy `dst[k][j] = src[k][i]` of the three state
/// arrays (all as long as `weights`): the resampling step of the default filter, one pass
/// over the particles in order. Particle `i`, the pick of the pointers `m_{i-1} .. m_i`
/// ([`systematic_counts`]), is written to `dst[k][m_{i-1} .. m_{i-1} + COPIES]` with one
/// [`COPIES`]-wide store per array when it has at most that many copies and the store stays
/// inside the arrays (nearly always); the entries from `m_i` on belong to later particles,
/// which overwrite them (their ranges start at `m_i` or later and they are written after
/// it), or, from `m_{N-1}` on, to the rounding shortfall, filled with the last particle at
/// the end. Otherwise the copies are written one by one. No branch on the weights that
/// goes either way often, and no second pass over the pointers.
#[inline(always)]
fn systematic_fill(weights: &[f64], total: f64, u0: f64, src: [&[f64]; 3], dst: [&mut [f64]; 3]) {
    let n = weights.len();
    if n == 0 || src.iter().any(|x| x.len() != n) || dst.iter().any(|x| x.len() != n) {
        return;
    }
    let [s, v, a] = src;
    let [s2, v2, a2] = dst;
    let mut end = 0;
    // (inline(always): left to itself, the compiler made a call per block of it)
    systematic_counts(
        weights,
        total,
        u0,
        n,
        #[inline(always)]
        |first, mut from, m| {
            let block = first..first + m.len();
            for (((&to, &s), &v), &a) in m
                .iter()
                .zip(&s[block.clone()])
                .zip(&v[block.clone()])
                .zip(&a[block])
            {
                if to <= from + COPIES && from + COPIES <= n {
                    store_pair(&mut s2[from..from + COPIES], s);
                    store_pair(&mut v2[from..from + COPIES], v);
                    store_pair(&mut a2[from..from + COPIES], a);
                } else {
                    for j in from..to {
                        (s2[j], v2[j], a2[j]) = (s, v, a);
                    }
                }
                from = to;
            }
            end = from;
        },
    );
    for j in end..n {
        (s2[j], v2[j], a2[j]) = (s[n - 1], v[n - 1], a[n - 1]);
    }
}

/// The resampling step as it was before [`systematic_fill`]: the marks of
/// [`systematic_indices`] (`marks`: N + 1 entries, all 0, and left so), then their running
/// maximum and the copy in a second pass. Kept as a second implementation to test against.
#[cfg(test)]
fn systematic_copy(
    weights: &[f64],
    total: f64,
    u0: f64,
    src: [&[f64]; 3],
    dst: [&mut [f64]; 3],
    marks: &mut [u32],
) {
    let n = weights.len();
    if src.iter().any(|x| x.len() != n) || dst.iter().any(|x| x.len() != n) || marks.len() != n + 1
    {
        return;
    }
    // n ≤ MAX_PARTICLES < 2³²: the indices fit in u32.
    systematic_counts(weights, total, u0, n, |first, mut from, m| {
        for (i, &to) in (first..).zip(m) {
            marks[from] = i as u32;
            from = to;
        }
    });
    let [s, v, a] = src;
    let [s2, v2, a2] = dst;
    let mut r = 0;
    for (j, m) in marks[..n].iter_mut().enumerate() {
        r = r.max(*m);
        *m = 0;
        // r < n: a particle index.
        let i = r as usize;
        s2[j] = s[i];
        v2[j] = v[i];
        a2[j] = a[i];
    }
    marks[n] = 0;
}

/// Multinomial resampling as paper B does it: each draw `u ∈ [0, c_N)` is located by binary
/// search in the cumulative weights `cdf` (non-decreasing): the first `i` with `cdf[i] > u`,
/// the last particle when rounding leaves `u` beyond the end.
pub fn multinomial_indices(cdf: &[f64], draws: &[f64], out: &mut [usize]) {
    if cdf.is_empty() {
        return;
    }
    let last = cdf.len() - 1;
    for (o, &u) in out.iter_mut().zip(draws) {
        *o = cdf.partition_point(|&c| c <= u).min(last);
    }
}

/// The `i`-th point of the R2 sequence in [0, 1)³ (Roberts 2018: additive recurrence with
/// powers of 1/φ₃, φ₃ = 1.2207440846… the real root of x⁴ = x + 1), shifted by `shift` mod 1,
/// kept inside (0, 1).
pub fn r2_point(i: usize, shift: [f64; 3]) -> [f64; 3] {
    const G: f64 = 1.220_744_084_605_759_5;
    const ALPHA: [f64; 3] = [1.0 / G, 1.0 / (G * G), 1.0 / (G * G * G)];
    let k = i as f64 + 1.0;
    let mut u = [0.0; 3];
    for d in 0..3 {
        let x = (shift[d] + k * ALPHA[d]).fract();
        u[d] = x.clamp(1e-12, 1.0 - 1e-12);
    }
    u
}

/// The standard normal quantile Φ⁻¹(p), 0 < p < 1: Acklam's rational approximation
/// (relative error < 1.2e-9), written out here because neither `rand_distr` nor `nalgebra`
/// offers it.
pub fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const P_LOW: f64 = 0.02425;
    let p = p.clamp(1e-300, 1.0 - 1e-16);
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    }
}

/// Shifts `x` so that its mean is exactly `mean`.
fn recentre(x: &mut [f64], mean: f64) {
    if x.is_empty() {
        return;
    }
    let shift = mean - x.iter().sum::<f64>() / x.len() as f64;
    x.iter_mut().for_each(|v| *v += shift);
}

impl AxisFilter for ParticleFilter {
    fn init(&mut self, t: f64, z: f64, r: f64) {
        let sd = r.sqrt();
        let (sv, sa) = (self.p.init_velocity_std, self.p.init_acceleration_std);
        // Randomized quasi-Monte Carlo: the R2 low-discrepancy sequence in the unit cube with
        // one random shift per initialization (Cranley–Patterson), mapped through the inverse
        // normal CDF. The measurements shrink the prior by ~15× in velocity and ~25× in
        // acceleration within 2 s, so only the few hundred initial particles near the truth
        // carry the posterior; a random sample of the prior leaves their weighted mean off
        // by millimetres per second, an evenly spread one by far less (tested).
        let shift: [f64; 3] = [self.rng.random(), self.rng.random(), self.rng.random()];
        for i in 0..self.p.particles {
            let u = r2_point(i, shift);
            self.s[i] = z + sd * inverse_normal_cdf(u[0]);
            self.v[i] = sv * inverse_normal_cdf(u[1]);
            self.a[i] = sa * inverse_normal_cdf(u[2]);
        }
        recentre(&mut self.s, z);
        recentre(&mut self.v, 0.0);
        recentre(&mut self.a, 0.0);
        if self.p.variant == PfVariant::Marginalized {
            // Every particle starts with the prior mean (0, 0) and the shared prior covariance.
            self.v.fill(0.0);
            self.a.fill(0.0);
            self.lin_cov = [sv * sv, 0.0, sa * sa];
        }
        self.uniform = true;
        self.ess = self.p.particles as f64;
        self.far_frames = 0;
        self.t = t;
        self.est = AxisState {
            s: z,
            v: 0.0,
            a: 0.0,
        };
    }

    fn update(&mut self, t: f64, z: f64, r: f64) -> bool {
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: this CPU has AVX2 (checked just above).
            return unsafe { self.update_avx2(t, z, r) };
        }
        self.update_portable(t, z, r)
    }

    fn estimate(&self) -> (f64, AxisState) {
        (self.t, self.est)
    }

    fn position_variance(&self) -> Option<f64> {
        Some(super::tracker::weighted_variance(&self.s, self.weights()))
    }
}

/// The particle filter on x, y, z, seeded from `config.seed` (one stream per axis); z has
/// `config.z_particles` particles (objects stand on a surface, see the key's doc).
pub fn tracker(config: &TrackingConfig) -> AxisTracker<ParticleFilter> {
    let p = PfParams::from_config(config);
    let pz = PfParams {
        particles: config.z_particles.max(1),
        ..p
    };
    let axis_seed = |axis: u64| config.seed ^ axis.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    AxisTracker::new(
        "pf",
        [
            ParticleFilter::new(p, axis_seed(1)),
            ParticleFilter::new(p, axis_seed(2)),
            ParticleFilter::new(pz, axis_seed(3)),
        ],
        config,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::tracker::{Observation, Tracker};

    fn counts(idx: &[usize], n: usize) -> Vec<usize> {
        let mut c = vec![0; n];
        for &i in idx {
            c[i] += 1;
        }
        c
    }

    #[test]
    fn systematic_gives_exact_multiplicities_on_fixed_weights() {
        let w = [0.5, 0.25, 0.125, 0.0, 0.125];
        for u0 in [0.0, 0.24, 0.5, 0.999] {
            let mut idx = [0usize; 8];
            systematic_indices(&w, 1.0, u0, &mut idx);
            assert_eq!(counts(&idx, 5), vec![4, 2, 1, 0, 1], "u0 = {u0}");
            assert!(idx.windows(2).all(|p| p[0] <= p[1]));
            // Unnormalized weights, the same result.
            let w3 = w.map(|x| 3.0 * x);
            let mut idx3 = [0usize; 8];
            systematic_indices(&w3, 3.0, u0, &mut idx3);
            assert_eq!(idx, idx3);
        }
        // 1000 draws from 3 weights: each count is floor or ceil of N·w.
        let w = [0.1234, 0.5, 0.3766];
        let mut idx = vec![0usize; 1000];
        systematic_indices(&w, 1.0, 0.37, &mut idx);
        for (c, wi) in counts(&idx, 3).iter().zip(w) {
            let e = wi * 1000.0;
            assert!(
                *c as f64 >= e.floor() && *c as f64 <= e.ceil(),
                "{c} vs {e}"
            );
        }
    }

    proptest::proptest! {
        #[test]
        fn systematic_counts_are_floor_or_ceil_of_n_w(
            raw in proptest::collection::vec(0.0f64..1.0, 1..40),
            n in 1usize..300,
            u0 in 0.0f64..1.0,
        ) {
            let total: f64 = raw.iter().sum();
            proptest::prop_assume!(total > 1e-6);
            let mut idx = vec![usize::MAX; n];
            systematic_indices(&raw, total, u0, &mut idx);
            let c = counts(&idx, raw.len());
            proptest::prop_assert_eq!(c.iter().sum::<usize>(), n);
            for (ci, wi) in c.iter().zip(&raw) {
                let e = wi / total * n as f64;
                // floor/ceil of N·w, with room for rounding when N·w is an integer
                proptest::prop_assert!(*ci as f64 >= (e - 1e-9).floor(), "count {} vs N·w {}", ci, e);
                proptest::prop_assert!(*ci as f64 <= (e + 1e-9).ceil(), "count {} vs N·w {}", ci, e);
            }
        }
    }

    #[test]
    fn systematic_copy_picks_what_systematic_indices_picks() {
        let w: Vec<f64> = (0..97)
            .map(|k| ((k * 37 % 11) as f64).powi(2) + 0.01)
            .collect();
        let total: f64 = w.iter().sum();
        let src: [Vec<f64>; 3] =
            [0.0, 1000.0, 2000.0].map(|o| (0..97).map(|k| o + k as f64).collect());
        let mut idx = vec![0; 97];
        systematic_indices(&w, total, 0.37, &mut idx);
        let mut dst = [vec![0.0; 97], vec![0.0; 97], vec![0.0; 97]];
        let [d0, d1, d2] = &mut dst;
        let mut marks = vec![0; 98];
        let src_refs = [&src[0][..], &src[1], &src[2]];
        systematic_copy(&w, total, 0.37, src_refs, [d0, d1, d2], &mut marks);
        assert!(marks.iter().all(|&m| m == 0), "the marks are left at 0");
        for (j, &i) in idx.iter().enumerate() {
            assert_eq!(
                [dst[0][j], dst[1][j], dst[2][j]],
                [src[0][i], src[1][i], src[2][i]]
            );
        }
        assert!(idx.windows(2).all(|p| p[0] <= p[1]) && idx.iter().any(|&i| i != idx[0]));
    }

    #[test]
    fn systematic_fill_copies_what_systematic_indices_picks() {
        // Even weights (at most two copies), uneven ones (many copies, many without any),
        // zero weights, lengths below and around the two-copy store, and a total above the
        // weights' sum (a shortfall at the end: the last particle).
        let even = |n: usize| (0..n).map(|k| 1.0 + 0.01 * ((k * 7 % 5) as f64)).collect();
        let uneven = |n: usize| {
            (0..n)
                .map(|k| ((k * 37 % 11) as f64).powi(4) * f64::from(k % 3 != 0))
                .collect()
        };
        let cases: Vec<Vec<f64>> = vec![
            vec![1.0],
            vec![0.0, 2.0],
            vec![3.0, 0.0, 0.0],
            even(97),
            uneven(97),
            even(1000),
            uneven(1003),
            uneven(2),
        ];
        for w in &cases {
            let n = w.len();
            let sum: f64 = w.iter().sum();
            let src: [Vec<f64>; 3] =
                [0.0, 1e4, 2e4].map(|o| (0..n).map(|k| o + k as f64).collect());
            for (total, u0) in [(sum, 0.0), (sum, 0.37), (sum, 0.999), (sum * 1.01, 0.5)] {
                let mut idx = vec![0; n];
                systematic_indices(w, total, u0, &mut idx);
                let mut dst = [vec![f64::NAN; n], vec![f64::NAN; n], vec![f64::NAN; n]];
                let [d0, d1, d2] = &mut dst;
                systematic_fill(w, total, u0, [&src[0], &src[1], &src[2]], [d0, d1, d2]);
                for (j, &i) in idx.iter().enumerate() {
                    let got = [dst[0][j], dst[1][j], dst[2][j]];
                    let want = [src[0][i], src[1][i], src[2][i]];
                    assert_eq!(got, want, "n {n}, total {total}, u0 {u0}, pointer {j}");
                }
            }
        }
    }

    #[test]
    fn the_avx2_update_gives_the_bits_of_the_portable_one() {
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        if std::arch::is_x86_feature_detected!("avx2") {
            for (variant, likelihood, ess_threshold) in [
                (PfVariant::Marginalized, Likelihood::StudentT, 1.0),
                (PfVariant::Marginalized, Likelihood::Mixture, 0.5),
                (PfVariant::Bootstrap, Likelihood::Gaussian, 0.5),
            ] {
                // Not a multiple of the block or of the lanes.
                let mut p = params(1003, Resampling::Systematic);
                (p.variant, p.likelihood, p.ess_threshold) = (variant, likelihood, ess_threshold);
                let (mut portable, mut avx2) =
                    (ParticleFilter::new(p, 4), ParticleFilter::new(p, 4));
                portable.init(0.0, 0.1, 1e-4);
                avx2.init(0.0, 0.1, 1e-4);
                for k in 1..60 {
                    let t = f64::from(k) / 30.0;
                    let z = 0.1 + 0.05 * t + 0.002 * (f64::from(k) * 1.7).sin();
                    // SAFETY: the CPU has AVX2 (checked above).
                    let kept = unsafe { avx2.update_avx2(t, z, 1e-4) };
                    assert_eq!(portable.update_portable(t, z, 1e-4), kept);
                    let bits = |f: &ParticleFilter| {
                        let (_, x) = f.estimate();
                        let (s, v, a) = f.particles();
                        let all = s.iter().chain(v).chain(a).chain(f.weights().unwrap_or(&[]));
                        (
                            [x.s, x.v, x.a].map(f64::to_bits),
                            all.map(|x| x.to_bits()).collect::<Vec<_>>(),
                        )
                    };
                    assert!(
                        bits(&portable) == bits(&avx2),
                        "{variant:?} {likelihood:?} frame {k}"
                    );
                }
                assert!(portable.resamples() > 0);
            }
        }
    }

    #[test]
    fn multinomial_binary_search_finds_the_right_particles() {
        // cdf of weights [0.5, 0.25, 0.125, 0.125]
        let cdf = [0.5, 0.75, 0.875, 1.0];
        let draws = [0.0, 0.49, 0.5, 0.6, 0.76, 0.8, 0.9, 0.999_999, 1.0];
        let mut idx = [9usize; 9];
        multinomial_indices(&cdf, &draws, &mut idx);
        assert_eq!(idx, [0, 0, 1, 1, 2, 2, 3, 3, 3]);
    }

    #[test]
    fn multinomial_multiplicities_match_weights_statistically() {
        let w = [0.1, 0.2, 0.3, 0.4];
        let mut cdf = [0.0; 4];
        let mut c = 0.0;
        for (ci, wi) in cdf.iter_mut().zip(w) {
            c += wi;
            *ci = c;
        }
        let n = 40_000;
        let mut rng = SmallRng::seed_from_u64(7);
        let draws: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
        let mut idx = vec![0; n];
        multinomial_indices(&cdf, &draws, &mut idx);
        let got = counts(&idx, 4);
        assert_eq!(got.iter().sum::<usize>(), n);
        for (g, wi) in got.iter().zip(w) {
            let expect = wi * n as f64;
            let sigma = (n as f64 * wi * (1.0 - wi)).sqrt();
            assert!((*g as f64 - expect).abs() < 5.0 * sigma, "{got:?}");
        }
    }

    fn params(n: usize, resampling: Resampling) -> PfParams {
        PfParams {
            particles: n,
            resampling,
            ..PfParams::from_config(&TrackingConfig::default())
        }
    }

    #[test]
    fn resampling_keeps_the_count_and_the_particles() {
        for scheme in [Resampling::Systematic, Resampling::Multinomial] {
            let mut pf = ParticleFilter::new(params(1000, scheme), 3);
            pf.init(0.0, 0.1, 1e-4);
            pf.update(0.033, 0.101, 1e-4);
            let (s, v, a) = pf.particles();
            assert_eq!((s.len(), v.len(), a.len()), (1000, 1000, 1000));
            assert!(pf.weights().is_none(), "all 1/N after resampling");
            assert_eq!(pf.resamples(), 1);
        }
    }

    #[test]
    fn ess_threshold_skips_resampling_while_weights_are_even() {
        let mut p = params(2000, Resampling::Systematic);
        p.ess_threshold = 0.01;
        let mut pf = ParticleFilter::new(p, 5);
        pf.init(0.0, 0.0, 1e-4);
        pf.update(0.033, 0.0, 1e-4);
        assert_eq!(pf.resamples(), 0);
        assert!(pf.ess() > 20.0 && pf.ess() < 2000.0);
        let sum: f64 = pf.weights().expect("uneven weights").iter().sum();
        assert!((sum - 1.0).abs() < 1e-12);
        // A far measurement makes the weights uneven: resampled.
        for k in 2..40 {
            pf.update(0.033 * k as f64, 0.05, 1e-6);
        }
        assert!(pf.resamples() > 0);
    }

    #[test]
    fn underflowing_weights_are_recomputed_in_the_log_domain() {
        for variant in [PfVariant::Marginalized, PfVariant::Bootstrap] {
            let mut p = params(500, Resampling::Systematic);
            p.variant = variant;
            p.likelihood = Likelihood::Gaussian;
            let mut pf = ParticleFilter::new(p, 1);
            pf.init(0.0, 0.0, 1e-4);
            assert!(pf.update(0.033, 0.001, 1e-4));
            assert_eq!(pf.log_domain_passes(), 0);
            // 1 m away with R = 1e-6: exp(-d²/2R) = exp(-5e5) = 0 for every particle.
            assert!(pf.update(0.066, 1.0, 1e-6));
            assert_eq!(pf.log_domain_passes(), 1);
            let (_, x) = pf.estimate();
            // The particles nearest the measurement carry the estimate towards it.
            assert!(x.s > 0.01 && x.s.is_finite(), "{variant:?} {}", x.s);
        }
    }

    #[test]
    fn far_measurement_does_not_underflow_to_nan() {
        for lik in [
            Likelihood::Gaussian,
            Likelihood::StudentT,
            Likelihood::Mixture,
        ] {
            let mut p = params(500, Resampling::Systematic);
            p.likelihood = lik;
            let mut pf = ParticleFilter::new(p, 1);
            pf.init(0.0, 0.0, 1e-4);
            // 1 km away with R = 1e-8: every Gaussian likelihood underflows in linear form.
            assert!(pf.update(0.033, 1000.0, 1e-8));
            let (_, x) = pf.estimate();
            assert!(
                x.s.is_finite() && x.v.is_finite() && x.a.is_finite(),
                "{lik:?}"
            );
        }
    }

    #[test]
    fn collapsed_weights_reinitialize_at_the_measurement() {
        let mut pf = ParticleFilter::new(params(100, Resampling::Systematic), 1);
        pf.init(0.0, 0.0, 1e-4);
        pf.s.iter_mut().for_each(|s| *s = f64::NAN);
        assert!(!pf.update(0.033, 0.2, 1e-4));
        let (t, x) = pf.estimate();
        assert_eq!((t, x.s), (0.033, 0.2));
        assert!(pf.particles().0.iter().all(|s| s.is_finite()));
    }

    #[test]
    fn same_seed_same_bits() {
        let run = |seed| {
            let c = TrackingConfig {
                particles: 256,
                seed,
                ..Default::default()
            };
            let mut tr = tracker(&c);
            for k in 0..30 {
                let t = k as f64 / 30.0;
                let _ = tr.update(t, &Observation::at(0.1 + 0.05 * t, 0.2, 0.0));
            }
            tr.predict(2.0).map(|e| e.position)
        };
        assert_eq!(run(9), run(9));
        assert_ne!(run(9), run(10));
    }

    #[test]
    fn a_cloud_that_lost_the_target_reinitializes() {
        let c = TrackingConfig {
            particles: 2048,
            ..Default::default()
        };
        let mut tr = tracker(&c);
        let mut t = 0.0;
        for _ in 0..60 {
            tr.update(t, &Observation::at(0.3, 0.2, 0.0)).unwrap();
            t += 1.0 / 30.0;
        }
        // One wrong detection 10 cm off: no reset.
        tr.update(t, &Observation::at(0.4, 0.2, 0.0)).unwrap();
        t += 1.0 / 30.0;
        assert_eq!(tr.stats().filter_resets, 0);
        // The object is moved 30 cm: after `divergence_frames` frames the x filter restarts there.
        for _ in 0..c.divergence_frames {
            tr.update(t, &Observation::at(0.6, 0.2, 0.0)).unwrap();
            t += 1.0 / 30.0;
        }
        assert_eq!(tr.stats().filter_resets, 1, "only the x axis diverged");
        let e = tr.estimate().unwrap();
        assert!((e.position.x - 0.6).abs() < 1e-3, "{}", e.position.x);
        assert!((e.position.y - 0.2).abs() < 0.01);
    }

    #[test]
    fn tail_likelihoods_ignore_an_outlier_more_than_gaussian() {
        // After settling on a still target, one 10 cm wrong detection.
        let shift = |lik| {
            let c = TrackingConfig {
                particles: 4096,
                likelihood: lik,
                ..Default::default()
            };
            let mut tr = tracker(&c);
            let mut t = 0.0;
            for _ in 0..90 {
                tr.update(t, &Observation::at(0.3, 0.0, 0.0)).unwrap();
                t += 1.0 / 30.0;
            }
            tr.update(t, &Observation::at(0.4, 0.0, 0.0)).unwrap();
            (tr.estimate().unwrap().position.x - 0.3).abs()
        };
        let g = shift(Likelihood::Gaussian);
        // (one wrong detection is not a divergence: see the next test)
        let st = shift(Likelihood::StudentT);
        let mx = shift(Likelihood::Mixture);
        assert!(st < 0.5 * g, "student-t {st} vs gaussian {g}");
        assert!(mx < 0.5 * g, "mixture {mx} vs gaussian {g}");
    }
}
