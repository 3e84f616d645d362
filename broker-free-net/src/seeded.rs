//! Counter-based random draws: every number is a pure function of its keys.
//!
//! A run is deterministic only if no result depends on the order in which processes run or in
//! which messages from different senders arrive (the determinism rules of the design). A
//! sequential generator shared by a receiver would hand out its numbers in arrival order, so two
//! back ends (or two runs of one back end) could give the same packet different fates. Here a draw
//! is instead computed from keys such as (run seed, purpose, sender, receiver, sent tick): the
//! packet a sender stamped at tick k on the link to a given receiver meets the same loss draw and
//! the same jitter draw wherever and whenever it is looked at.
//!
//! The hash is the splitmix64 finalizer chained over the keys. It avalanches fully, so keys that
//! differ by one (consecutive ticks or ids, which is how keys vary here) give unrelated draws; the
//! tests below check the moments and the lag-1 correlation of such draws.

/// Golden-ratio increment of splitmix64, added before every finalization.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// Why a draw is made; used as one of the keys so that draws for different purposes on the same
/// packet are independent. Discriminants are fixed so streams do not change when variants are
/// added.
#[repr(u64)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Purpose {
    /// Whether a packet is lost (Bernoulli loss, or the loss draw inside a Gilbert–Elliott state).
    Loss = 1,
    /// The random part of a packet's delay.
    Jitter = 2,
    /// The state transition of a link's Gilbert–Elliott chain.
    GilbertElliott = 3,
    /// GRAPE's random stamp τ (Algorithm 1, eq. 3 of the paper).
    GrapeStamp = 4,
    /// Random initial placement of robots and targets.
    Placement = 5,
    /// The random displacement of the leaders' starts between trials (`run.start_jitter`).
    StartJitter = 6,
    /// The random graphs of a flapping leaders' graph (`net.flapping`).
    Flapping = 7,
    /// Whether a packet is lost by the range-dependent radio (`loss = { kind = "range" }`).
    RangeLoss = 8,
    /// Whether the link delivers a packet a second time (`duplicate_p`).
    Duplicate = 9,
    /// The random part of the delay of a packet's second copy.
    DuplicateJitter = 10,
    /// Which robots a stress profile's churn kills, restarts and adds, when and where
    /// (`corral stress`).
    Churn = 100,
}

impl Purpose {
    /// The value this purpose contributes to a key list.
    pub const fn key(self) -> u64 {
        self as u64
    }
}

/// The splitmix64 output function: a bijection on `u64` with full avalanche.
const fn finalize(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hashes a list of keys to 64 well-mixed bits; order matters (`[a, b]` and `[b, a]` differ).
pub fn mix(keys: &[u64]) -> u64 {
    keys.iter()
        .fold(GAMMA, |h, &k| finalize(h.wrapping_add(GAMMA) ^ k))
}

/// The top 53 bits of `bits` as a float uniform in `[0, 1)`.
fn unit_from(bits: u64) -> f64 {
    const SCALE: f64 = 1.0 / (1u64 << 53) as f64;
    (bits >> 11) as f64 * SCALE
}

/// A draw uniform in `[0, 1)` with 53 bits of resolution, determined by `keys`.
pub fn unit(keys: &[u64]) -> f64 {
    unit_from(mix(keys))
}

/// A standard normal draw (mean 0, variance 1) determined by `keys`, by Box–Muller from two
/// uniforms derived from the keys' hash. Always finite: |result| < 8.6.
pub fn standard_normal(keys: &[u64]) -> f64 {
    let h = mix(keys);
    box_muller(unit_from(h), unit_from(finalize(h.wrapping_add(GAMMA))))
}

/// Box–Muller for `u1, u2` in `[0, 1)`. The radius uses `1 - u1`, which lies in `(0, 1]`, so the
/// logarithm is finite even when `u1 == 0`.
fn box_muller(u1: f64, u2: f64) -> f64 {
    let radius = (-2.0 * (1.0 - u1).ln()).sqrt();
    radius * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: u64 = 100_000;

    /// Sample mean and (population) variance of `N` draws keyed by `[seed, i]`.
    fn moments(draw: impl Fn(&[u64]) -> f64) -> (f64, f64) {
        let xs: Vec<f64> = (0..N).map(|i| draw(&[42, i])).collect();
        let mean = xs.iter().sum::<f64>() / N as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / N as f64;
        (mean, var)
    }

    #[test]
    fn unit_has_the_mean_and_variance_of_a_uniform() {
        // U(0,1): mean 1/2, variance 1/12. Standard errors for N = 1e5: mean sqrt(1/12/N) = 9.1e-4;
        // variance sqrt((1/80 - 1/144)/N) = 2.4e-4. Bounds are 5 standard errors.
        let (mean, var) = moments(unit);
        assert!((mean - 0.5).abs() < 5.0 * 9.1e-4, "mean {mean}");
        assert!((var - 1.0 / 12.0).abs() < 5.0 * 2.4e-4, "variance {var}");
        assert!((0..N).all(|i| (0.0..1.0).contains(&unit(&[7, i]))));
    }

    #[test]
    fn consecutive_counters_are_uncorrelated() {
        // Lag-1 correlation of draws at counters i and i+1; its standard error is
        // 1/sqrt(N) = 3.2e-3, the bound is 5 standard errors.
        let xs: Vec<f64> = (0..N).map(|i| unit(&[3, i]) - 0.5).collect();
        let cov: f64 = xs.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (N - 1) as f64;
        let corr = cov * 12.0;
        assert!(corr.abs() < 5.0 * 3.2e-3, "lag-1 correlation {corr}");
    }

    #[test]
    fn standard_normal_has_mean_zero_and_unit_std() {
        // N(0,1): the mean's standard error is 1/sqrt(N) = 3.2e-3; the sample variance's is
        // sqrt(2/N) = 4.5e-3. Bounds are 5 standard errors.
        let (mean, var) = moments(standard_normal);
        assert!(mean.abs() < 5.0 * 3.2e-3, "mean {mean}");
        assert!((var - 1.0).abs() < 5.0 * 4.5e-3, "variance {var}");
    }

    #[test]
    fn box_muller_is_finite_at_the_edges_of_its_inputs() {
        let largest_below_one = 1.0 - f64::EPSILON / 2.0;
        for u1 in [0.0, largest_below_one] {
            for u2 in [0.0, 0.25, largest_below_one] {
                assert!(box_muller(u1, u2).is_finite(), "u1 {u1}, u2 {u2}");
            }
        }
        assert_eq!(box_muller(0.0, 0.3), 0.0);
    }

    #[test]
    fn keys_are_order_sensitive_and_purposes_separate_streams() {
        assert_ne!(mix(&[1, 2]), mix(&[2, 1]));
        assert_ne!(mix(&[0]), mix(&[0, 0]));
        let loss = [9, Purpose::Loss.key(), 1, 2, 100];
        let jitter = [9, Purpose::Jitter.key(), 1, 2, 100];
        assert_ne!(unit(&loss), unit(&jitter));
        assert_eq!(unit(&loss), unit(&loss));
    }
}
