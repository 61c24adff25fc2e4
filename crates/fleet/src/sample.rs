//! Deterministic sampling: a counter-based generator keyed by (seed, sample index,
//! parameter) and the distributions of a study.
//!
//! # The generator
//!
//! Every parameter of every sample draws from its own stream of SplitMix64 outputs
//! (Steele, Lea & Flood 2014; the finaliser of Stafford's "Mix13"). The stream of
//! parameter `p` of sample `i` under seed `s` starts from the key
//!
//! ```text
//! key = mix(mix(s) ^ mix(i + 0x9E3779B97F4A7C15) ^ tag(p))
//! ```
//!
//! where `mix` is the SplitMix64 finaliser and `tag(p)` is the FNV-1a hash of the
//! parameter's name; draw `d` of the stream is `mix(key + (d + 1)·0x9E3779B97F4A7C15)`.
//! So a sample's values depend on (seed, sample index, parameter name) alone: not on the
//! thread that computes it, the shard it falls in, the order samples are computed in,
//! nor on which other parameters the study varies. Uniform variates are the top 53 bits
//! scaled to [0, 1).
//!
//! # Distributions
//!
//! * uniform on [min, max]: `min + u·(max − min)`;
//! * truncated normal: rejection — Box–Muller pairs from the stream until one lies in
//!   [min, max] (the exact truncated distribution; the study loader refuses windows that
//!   hold less than 0.1 % of the normal's mass, so rejection ends quickly);
//! * explicit lists, cycled (`values[i % len]`) or as a full-factorial grid (see
//!   [`super::study::Sweep`]);
//! * a fixed number.

/// The golden-ratio increment of SplitMix64.
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// The SplitMix64 output finaliser: a bijective 64-bit mix.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a (64-bit) of `bytes`: the parameter tags and the study hash.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// The random stream of one parameter of one sample (see the module docs).
#[derive(Debug, Clone)]
pub struct Stream {
    key: u64,
    draw: u64,
}

impl Stream {
    /// The stream of parameter `name` of sample `index` under `seed`.
    pub fn new(seed: u64, index: u64, name: &str) -> Self {
        let key = mix64(mix64(seed) ^ mix64(index.wrapping_add(GOLDEN)) ^ fnv1a64(name.as_bytes()));
        Self { key, draw: 0 }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.draw += 1;
        mix64(self.key.wrapping_add(self.draw.wrapping_mul(GOLDEN)))
    }

    /// A uniform variate in [0, 1) with 53 random bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A pair of independent standard normal variates (Box–Muller).
    pub fn normal_pair(&mut self) -> (f64, f64) {
        // 1 − u lies in (0, 1], so the logarithm is finite.
        let r = (-2.0 * (1.0 - self.uniform()).ln()).sqrt();
        let theta = std::f64::consts::TAU * self.uniform();
        (r * theta.cos(), r * theta.sin())
    }
}

/// Most rejection rounds of a truncated normal before falling back to the window's
/// midpoint (never reached for windows the loader accepts: the chance is below 1e-400).
const MAX_REJECTION_ROUNDS: usize = 1_000_000;

/// A draw of N(mean, sd²) truncated to [min, max], by rejection.
pub fn truncated_normal(s: &mut Stream, mean: f64, sd: f64, min: f64, max: f64) -> f64 {
    for _ in 0..MAX_REJECTION_ROUNDS {
        let (a, b) = s.normal_pair();
        for z in [a, b] {
            let x = mean + sd * z;
            if (min..=max).contains(&x) {
                return x;
            }
        }
    }
    0.5 * (min + max)
}

/// Standard normal CDF Φ(z), from the complementary error function (W. J. Cody's
/// rational Chebyshev approximation as in Numerical Recipes `erfcc`, relative error
/// below 1.2e-7): good enough to judge how much mass a truncation window holds.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z / std::f64::consts::SQRT_2)
}

fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = {
            let mut s = Stream::new(42, 7, "capacity_fade");
            (0..4).map(|_| s.next_u64()).collect()
        };
        let b: Vec<u64> = {
            let mut s = Stream::new(42, 7, "capacity_fade");
            (0..4).map(|_| s.next_u64()).collect()
        };
        assert_eq!(a, b);
        let c = Stream::new(42, 8, "capacity_fade").next_u64();
        let d = Stream::new(42, 7, "r_growth").next_u64();
        let e = Stream::new(43, 7, "capacity_fade").next_u64();
        assert!(c != a[0] && d != a[0] && e != a[0]);
    }

    #[test]
    fn uniform_mean_and_range() {
        let n = 20_000;
        let mut sum = 0.0;
        for i in 0..n {
            let u = Stream::new(1, i, "x").uniform();
            assert!((0.0..1.0).contains(&u));
            sum += u;
        }
        assert!((sum / n as f64 - 0.5).abs() < 0.01);
    }

    #[test]
    fn normal_cdf_values() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_cdf(1.0) - 0.841_344_746).abs() < 1e-6);
        assert!((normal_cdf(-1.959_963_985) - 0.025).abs() < 1e-6);
    }
}
