//! The one source of randomness: a seed, split into named independent streams.
//!
//! Each consumer asks for its own stream by name (`rng.stream("sim.wind")`). Streams are ChaCha8
//! generators keyed by (seed, hash of the name), so adding a consumer, or changing the order in
//! which systems run, never changes the numbers another consumer sees. That is what makes a
//! simulated run bit-for-bit reproducible for a seed.
use bevy::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The run's seed; hands out named, independent random streams.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeededRng {
    seed: u64,
}

impl SeededRng {
    /// A generator factory for `seed`.
    pub fn new(seed: u64) -> Self {
        Self { seed }
    }

    /// The run's seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The random stream called `name`: the same numbers for the same (seed, name), every run.
    pub fn stream(&self, name: &str) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(fnv1a64(name.as_bytes()));
        rng
    }
}

/// FNV-1a, 64 bit: a stable hash (unlike `DefaultHasher`, promised not to change between Rust
/// releases), used to name streams.
fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn same_seed_and_name_give_same_numbers() {
        let a: Vec<u32> = SeededRng::new(3).stream("x").random_iter().take(8).collect();
        let b: Vec<u32> = SeededRng::new(3).stream("x").random_iter().take(8).collect();
        assert_eq!(a, b);
    }

    #[test]
    fn streams_and_seeds_are_independent() {
        let a: u64 = SeededRng::new(3).stream("x").random();
        let b: u64 = SeededRng::new(3).stream("y").random();
        let c: u64 = SeededRng::new(4).stream("x").random();
        assert_ne!(a, b);
        assert_ne!(a, c);
    }
}
