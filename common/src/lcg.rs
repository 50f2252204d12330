//! A deterministic uniform generator for property tests and sweeps: the
//! same seed gives the same numbers on every machine.

/// Knuth's MMIX linear congruential generator; the top 53 bits make the double.
#[derive(Clone, Copy, Debug)]
pub struct Lcg(pub u64);

impl Lcg {
    /// Three draws in [−a, a), in order: a random joint vector.
    pub fn symmetric3(&mut self, a: f64) -> [f64; 3] {
        [
            self.uniform(-a, a),
            self.uniform(-a, a),
            self.uniform(-a, a),
        ]
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}
