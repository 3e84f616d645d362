//! What the law tests share: a deterministic random source and the single-integrator world
//! ẋ_i = sat(u_i) integrated by forward Euler.

use corral_agent::laws::saturate;
use nalgebra::Vector2;

/// The world's step (s), as in the default scenarios.
pub const DT: f64 = 0.01;

/// The actuator limit σ_max (m/s) the world saturates every input to.
pub const ACTUATOR_LIMIT: f64 = 1.0;

/// splitmix64: a small deterministic generator for initial positions and random graphs.
pub struct SplitMix(pub u64);

impl SplitMix {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A point uniform in the square [lo, hi)².
    pub fn point(&mut self, lo: f64, hi: f64) -> Vector2<f64> {
        Vector2::new(self.uniform(lo, hi), self.uniform(lo, hi))
    }
}

/// One forward-Euler step of ẋ_i = sat(u_i) for every robot, in index order; returns the
/// inputs as applied (saturated).
pub fn euler_step(x: &mut [Vector2<f64>], u: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    x.iter_mut()
        .zip(u)
        .map(|(x, u)| {
            let applied = saturate(*u, ACTUATOR_LIMIT);
            *x += applied * DT;
            applied
        })
        .collect()
}
