//! A small deterministic random generator, for training (shuffles, initial weights, random
//! changes) and for test and benchmark data: the same seed gives the same numbers on every
//! machine, with no crate.

/// A small deterministic generator (xorshift64*).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in 0..n.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    /// `n` values uniform in [−1, 1) (test and benchmark data).
    pub fn uniform(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| (self.unit() * 2.0 - 1.0) as f32).collect()
    }
    /// `n` values in [−1, 1) on a grid of 1/64: sums of a few dozen of their products are
    /// exact in f32 whatever the order, so a test can compare distances exactly.
    pub fn grid(&mut self, n: usize) -> Vec<f32> {
        (0..n)
            .map(|_| self.below(128) as f32 / 64.0 - 1.0)
            .collect()
    }
}
