//! Standard normal samples by the ziggurat method (Marsaglia & Tsang, "The Ziggurat Method
//! for Generating Random Variables", J. Stat. Softw. 5(8), 2000), 256 layers, with the
//! layer index and the uniform taken from separate bits of one 64-bit draw (Doornik, "An
//! Improved Ziggurat Method to Generate Normal Random Samples", 2005).
//!
//! The density `f(x) = exp(−x²/2)` (unnormalized) is covered by 256 layers of equal area
//! `v`: layer `i` spans `|x| < x_i`, heights `f(x_i) .. f(x_{i+1})`, with `x_1 = r`,
//! `x_0 = v / f(r)` (the base layer with the tail beyond `r`), `x_{i+1} = f⁻¹(v / x_i + f(x_i))`,
//! `x_256 = 0`; `r = 3.654152885361009`, `v = 4.928673233992336e-3` (Marsaglia & Tsang's
//! 256-layer constants). A sample: `i` from 8 bits, a sign bit, `u ∈ [0, 1)` from 53 bits,
//! `x = u · x_i`; accepted at once when `x < x_{i+1}` (≈ 99 % of draws); otherwise the
//! base layer samples the tail (Marsaglia 1964: `a = −ln U₁ / r`, `b = −ln U₂`, accept when
//! `2b > a²`, return `r + a`) and the others test the wedge against `f` itself. Exact in
//! distribution; the fast path is a table load, a multiply and a compare, where
//! `rand_distr`'s `StandardNormal` (not inlined across crates) took ~56 instructions per
//! sample in the particle filter's loop (callgrind). [`Ziggurat::fill32`], the particle
//! filter's, takes two samples from each 64-bit draw (layer, sign and a 23-bit `u` from each
//! half): the generator, a third of the fast path's work, runs half as often.

use std::sync::OnceLock;

use rand::{Rng, RngCore};

const LAYERS: usize = 256;
const R: f64 = 3.654_152_885_361_009;
const V: f64 = 4.928_673_233_992_336e-3;

/// The layer edges `x_0 .. x_256` and `f` at them.
struct Tables {
    x: [f64; LAYERS + 1],
    f: [f64; LAYERS + 1],
}

fn density(x: f64) -> f64 {
    (-0.5 * x * x).exp()
}

fn tables() -> &'static Tables {
    static TABLES: OnceLock<Tables> = OnceLock::new();
    TABLES.get_or_init(|| {
        let mut x = [0.0; LAYERS + 1];
        x[0] = V / density(R);
        x[1] = R;
        for i in 1..LAYERS - 1 {
            x[i + 1] = (-2.0 * (V / x[i] + density(x[i])).ln()).sqrt();
        }
        x[LAYERS] = 0.0;
        let mut f = [0.0; LAYERS + 1];
        for (fi, &xi) in f.iter_mut().zip(&x) {
            *fi = density(xi);
        }
        Tables { x, f }
    })
}

/// `x` (≥ 0) negated when bit 8 of the draw `bits` is set: the sign bit flipped, the same
/// value as `-x` without a branch on a random bit (a mispredicted branch every other draw
/// cost more than the rest of the fast path).
#[inline(always)]
fn with_sign(x: f64, bits: u64) -> f64 {
    f64::from_bits(x.to_bits() ^ ((bits & 0x100) << 55))
}

/// A standard normal sampler; [`Ziggurat::new`] builds the tables once per process.
#[derive(Clone, Copy)]
pub struct Ziggurat {
    t: &'static Tables,
}

impl std::fmt::Debug for Ziggurat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Ziggurat")
    }
}

impl Default for Ziggurat {
    fn default() -> Self {
        Self::new()
    }
}

impl Ziggurat {
    /// The sampler (the first call in a process computes the 4 KB of tables).
    pub fn new() -> Self {
        Ziggurat { t: tables() }
    }

    /// One N(0, 1) sample.
    #[inline(always)]
    pub fn sample<G: RngCore + ?Sized>(&self, rng: &mut G) -> f64 {
        loop {
            let bits = rng.next_u64();
            match self.fast(bits) {
                Ok(x) => return x,
                Err((i, x)) => {
                    if let Some(x) = self.slow(rng, i, x) {
                        return with_sign(x, bits);
                    }
                }
            }
        }
    }

    /// Fills `out` with N(0, 1) samples: the same numbers in the same order as
    /// `out.len()` calls of [`Ziggurat::sample`] on `rng`, and `rng` ends in the same
    /// state, but faster: the generator is worked on as a local copy that the fast path
    /// keeps in registers. (A `&mut` generator that the out-of-line slow path may reach
    /// lives in memory, so every draw stores and reloads its state; here only the ≈ 1 %
    /// of draws that take the slow path move it through memory.)
    pub fn fill<G: RngCore + Clone>(&self, rng: &mut G, out: &mut [f64]) {
        let mut r = rng.clone();
        for o in out.iter_mut() {
            *o = loop {
                let bits = r.next_u64();
                match self.fast(bits) {
                    Ok(x) => break x,
                    Err((i, x)) => {
                        let (back, y) = self.slow_owned(r, i, x);
                        r = back;
                        if let Some(y) = y {
                            break with_sign(y, bits);
                        }
                    }
                }
            };
        }
        *rng = r;
    }

    /// Fills `out` with N(0, 1) samples, two from each 64-bit draw: each 32-bit half gives
    /// the layer (bits 0–7), the sign (bit 8) and `u` (bits 9–31, a resolution of 2⁻²³ of
    /// the layer's width instead of 2⁻⁵³), so the generator runs half as often. The slow
    /// path is [`Ziggurat::sample`]'s. The particle filter's draws; a different stream from
    /// [`Ziggurat::fill`]'s.
    pub fn fill32<G: RngCore + Clone>(&self, rng: &mut G, out: &mut [f64]) {
        let mut r = rng.clone();
        let mut k = 0;
        while k < out.len() {
            let bits = r.next_u64();
            let halves = [bits & 0xffff_ffff, bits >> 32];
            // Both halves inside their rectangles (≈ 98 %): two samples, one branch.
            if let (Some(pair), Ok(x), Ok(y)) = (
                out.get_mut(k..k + 2),
                self.fast32(halves[0]),
                self.fast32(halves[1]),
            ) {
                pair.copy_from_slice(&[x, y]);
                k += 2;
                continue;
            }
            for half in halves {
                let Some(o) = out.get_mut(k) else { break };
                match self.fast32(half) {
                    Ok(x) => {
                        *o = x;
                        k += 1;
                    }
                    Err((i, x)) => {
                        let (back, y) = self.slow_owned(r, i, x);
                        r = back;
                        if let Some(y) = y {
                            *o = with_sign(y, half);
                            k += 1;
                        }
                    }
                }
            }
        }
        *rng = r;
    }

    /// [`Ziggurat::fast`] for a 32-bit draw (in the low bits of `bits`): `u` from bits 9–31.
    #[inline(always)]
    fn fast32(&self, bits: u64) -> Result<f64, (usize, f64)> {
        self.in_layer(bits, (bits >> 9) as f64 * (1.0 / (1u64 << 23) as f64))
    }

    /// The fast path of one draw `bits`: the signed sample when it lies inside its layer's
    /// inner rectangle (≈ 99 %), else the layer and the unsigned candidate for the slow path.
    #[inline(always)]
    fn fast(&self, bits: u64) -> Result<f64, (usize, f64)> {
        self.in_layer(bits, (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64))
    }

    /// The candidate `u · x_i` of layer `i` (bits 0–7 of `bits`, the sign in bit 8), `u ∈ [0, 1)`.
    #[inline(always)]
    fn in_layer(&self, bits: u64, u: f64) -> Result<f64, (usize, f64)> {
        let i = (bits & 0xff) as usize;
        // `i + 1 ≤ 256`: both indices are inside the 257-entry tables.
        let x = u * self.t.x[i];
        if x < self.t.x[i + 1] {
            Ok(with_sign(x, bits))
        } else {
            Err((i, x))
        }
    }

    /// [`Ziggurat::slow`] on a generator passed by value and handed back (see
    /// [`Ziggurat::fill`]).
    #[cold]
    #[inline(never)]
    fn slow_owned<G: RngCore>(&self, mut rng: G, i: usize, x: f64) -> (G, Option<f64>) {
        let y = self.slow(&mut rng, i, x);
        (rng, y)
    }

    /// The ≈ 1 % of draws outside the layer's inner rectangle.
    #[cold]
    #[inline(never)]
    fn slow<G: RngCore + ?Sized>(&self, rng: &mut G, i: usize, x: f64) -> Option<f64> {
        if i == 0 {
            loop {
                // 1 − U ∈ (0, 1]: the logarithms stay finite.
                let a = -(1.0 - rng.random::<f64>()).ln() / R;
                let b = -(1.0 - rng.random::<f64>()).ln();
                if 2.0 * b > a * a {
                    return Some(R + a);
                }
            }
        }
        let y = self.t.f[i] + rng.random::<f64>() * (self.t.f[i + 1] - self.t.f[i]);
        (y < density(x)).then_some(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::SmallRng;

    #[test]
    fn the_layers_close_at_zero_with_equal_areas() {
        let t = tables();
        // The recursion must land near x = 0 at the top (the constants fit 256 layers).
        assert!(
            t.x[LAYERS - 1] > 0.0 && t.x[LAYERS - 1] < 0.3,
            "{}",
            t.x[LAYERS - 1]
        );
        assert!(t.x.windows(2).all(|w| w[0] > w[1]));
        // Top layer: area x_255 · (1 − f(x_255)) equals v.
        let top = t.x[LAYERS - 1] * (1.0 - t.f[LAYERS - 1]);
        assert!((top - V).abs() < 1e-6 * V.max(1e-12) + 1e-9, "{top} vs {V}");
    }

    /// Φ(x) from erf's Taylor series (cancellation leaves ~1e-10 at |x| ≤ 5.7; beyond, Φ is
    /// within 1e-8 of 0 or 1): far finer than the KS test's 2e-3.
    fn phi(x: f64) -> f64 {
        let z = x / std::f64::consts::SQRT_2;
        if z.abs() > 4.0 {
            return if z > 0.0 { 1.0 } else { 0.0 };
        }
        let (mut term, mut sum, mut n) = (z, z, 0.0);
        while term.abs() > 1e-17 * sum.abs().max(1e-300) {
            n += 1.0;
            term *= -z * z / n;
            sum += term / (2.0 * n + 1.0);
        }
        0.5 * (1.0 + 2.0 / std::f64::consts::PI.sqrt() * sum)
    }

    #[test]
    fn samples_are_standard_normal() {
        let z = Ziggurat::new();
        let mut rng = SmallRng::seed_from_u64(42);
        assert_standard_normal((0..1_000_000).map(|_| z.sample(&mut rng)).collect());
    }

    #[test]
    fn samples_of_fill32_are_standard_normal() {
        let z = Ziggurat::new();
        let mut rng = SmallRng::seed_from_u64(42);
        let mut xs = vec![0.0; 1_000_000];
        // In pieces of odd lengths, as the particle filter's blocks may be.
        for piece in xs.chunks_mut(333) {
            z.fill32(&mut rng, piece);
        }
        assert_standard_normal(xs);
    }

    /// Moments, tails and the Kolmogorov–Smirnov distance of 10⁶ samples.
    fn assert_standard_normal(mut xs: Vec<f64>) {
        let n = xs.len();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let kurt = xs.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n as f64 / (var * var);
        // Standard errors at n = 10⁶: mean 0.001, variance 0.0014, kurtosis 0.005.
        assert!(mean.abs() < 0.005, "{mean}");
        assert!((var - 1.0).abs() < 0.007, "{var}");
        assert!((kurt - 3.0).abs() < 0.03, "{kurt}");
        // Tails: P(|x| > 3) = 2.6998e-3, P(|x| > 4) = 6.334e-5 (binomial σ 5.2e-5 and 8e-6).
        let beyond = |c: f64| xs.iter().filter(|x| x.abs() > c).count() as f64 / n as f64;
        assert!((beyond(3.0) - 2.6998e-3).abs() < 2.6e-4, "{}", beyond(3.0));
        assert!((beyond(4.0) - 6.334e-5).abs() < 4e-5, "{}", beyond(4.0));
        assert!(xs.iter().any(|&x| x > R) && xs.iter().any(|&x| x < -R));
        // Kolmogorov–Smirnov against Φ: critical value at α = 0.001 is 1.95/√n.
        xs.sort_by(f64::total_cmp);
        let d = xs
            .iter()
            .enumerate()
            .map(|(k, &x)| {
                let p = phi(x);
                (p - k as f64 / n as f64)
                    .abs()
                    .max(((k + 1) as f64 / n as f64 - p).abs())
            })
            .fold(0.0, f64::max);
        assert!(d < 1.95 / (n as f64).sqrt(), "KS distance {d}");
    }

    #[test]
    fn fill_draws_what_sample_draws() {
        let z = Ziggurat::new();
        let (mut a, mut b) = (SmallRng::seed_from_u64(3), SmallRng::seed_from_u64(3));
        // Enough draws that the slow path (tail and wedges, ≈ 1 %) is taken many times.
        let mut filled = vec![0.0; 100_000];
        z.fill(&mut a, &mut filled);
        let sampled: Vec<f64> = (0..filled.len()).map(|_| z.sample(&mut b)).collect();
        assert!(
            filled
                .iter()
                .zip(&sampled)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        assert!(filled.iter().any(|&x| x < 0.0) && filled.iter().any(|&x| x > R));
        // Both generators end in the same state.
        assert_eq!(a.next_u64(), b.next_u64());
    }

    #[test]
    fn same_seed_same_samples() {
        let z = Ziggurat::new();
        let (mut a, mut b) = (SmallRng::seed_from_u64(9), SmallRng::seed_from_u64(9));
        for _ in 0..1000 {
            assert_eq!(z.sample(&mut a).to_bits(), z.sample(&mut b).to_bits());
        }
    }
}
