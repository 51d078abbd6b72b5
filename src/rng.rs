//! Seeded, named random streams.
//!
//! Every random decision in a run comes from one run seed. A [`Purpose`] names what the draws are
//! for; together with up to three integer coordinates (agent, link, sequence, tick ...) it selects
//! an independent stream. Streams are portable: [`stream`] builds a ChaCha8 generator from a
//! SplitMix64 mix of the coordinates, and [`unit()`] is a stateless draw for per-message decisions,
//! so the same seed gives the same run on any machine, in tasks or processes.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The generator type behind every stream.
pub type Rng = ChaCha8Rng;

/// What a stream of draws is for.
///
/// The discriminants are part of the determinism contract: changing one changes every run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// The ground-truth field.
    Field = 1,
    /// The uncertainty map.
    Uncertainty = 2,
    /// Target placement.
    Targets = 3,
    /// Noise of the a-priori map.
    Prior = 4,
    /// A sensor's readings and detections (agent, tick).
    Sensor = 5,
    /// The link model's Bernoulli loss (receiver, sender, sequence).
    Loss = 6,
    /// The link model's jitter (receiver, sender, sequence).
    Jitter = 7,
    /// Gilbert–Elliott state transitions (receiver, sender, sequence).
    Burst = 8,
    /// A policy's own draws (agent).
    Policy = 9,
    /// Start positions.
    Start = 10,
    /// Training episode seeds.
    Episode = 11,
    /// Tests and benchmarks that need reproducible data.
    Test = 12,
    /// The canopy's patches.
    Canopy = 13,
    /// Decoy placement.
    Decoys = 14,
    /// A fresh TD network's weights (kind).
    Init = 15,
}

/// SplitMix64 finaliser: a bijective 64-bit mix.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A 64-bit key for (seed, purpose, a, b, c).
#[inline]
pub fn key(seed: u64, purpose: Purpose, a: u64, b: u64, c: u64) -> u64 {
    let mut h = mix64(seed ^ 0x6865_7473_6561_7263); // "hetsearc"
    h = mix64(h ^ purpose as u64);
    h = mix64(h ^ a);
    h = mix64(h ^ b);
    mix64(h ^ c)
}

/// An independent generator for (seed, purpose, a, b, c).
pub fn stream(seed: u64, purpose: Purpose, a: u64, b: u64, c: u64) -> Rng {
    let k = key(seed, purpose, a, b, c);
    let mut bytes = [0u8; 32];
    let mut s = k;
    for chunk in bytes.chunks_mut(8) {
        s = mix64(s);
        chunk.copy_from_slice(&s.to_le_bytes());
    }
    ChaCha8Rng::from_seed(bytes)
}

/// A stateless uniform draw in `[0, 1)` for (seed, purpose, a, b, c).
#[inline]
pub fn unit(seed: u64, purpose: Purpose, a: u64, b: u64, c: u64) -> f64 {
    (key(seed, purpose, a, b, c) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A standard normal draw from `rng`.
///
/// It uses rand_distr's ziggurat: portable, and a few times cheaper than Box–Muller, which matters
/// since every reading draws one.
pub fn normal(rng: &mut Rng) -> f64 {
    use rand::Rng as _;
    rng.sample(rand_distr::StandardNormal)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4).map(|_| stream(7, Purpose::Field, 0, 0, 0).random()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let b: u64 = stream(7, Purpose::Field, 1, 0, 0).random();
        let c: u64 = stream(8, Purpose::Field, 0, 0, 0).random();
        assert_ne!(a[0], b);
        assert_ne!(a[0], c);
    }

    #[test]
    fn unit_is_uniform_enough() {
        let n = 100_000;
        let mean: f64 = (0..n).map(|i| unit(1, Purpose::Loss, i, 0, 0)).sum::<f64>() / n as f64;
        // Standard error of the mean of U(0,1) over 1e5 draws is ~0.0009.
        assert!((mean - 0.5).abs() < 0.005, "mean {mean}");
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut r = stream(3, Purpose::Test, 0, 0, 0);
        let n = 50_000;
        let xs: Vec<f64> = (0..n).map(|_| normal(&mut r)).collect();
        let m = xs.iter().sum::<f64>() / n as f64;
        let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n as f64;
        assert!(m.abs() < 0.02 && (v - 1.0).abs() < 0.03, "mean {m} var {v}");
    }
}
