//! The delay-aware neighbour weight of a pinned leader's row (`agent.gains.delay_aware`).
//!
//! Under a neighbour-only delay (a robot's own position is current, its neighbours' states are
//! τ_ij old) the bounded law moves each leader towards the fixed point of its row,
//!
//! r_i = (Σ_j a_ij z_j(t − τ_ij) + b_i x_k) / (Σ_j a_ij + b_i),  z = x − h,
//!
//! a convex combination (docs/discrete-time.md), so with e = z − x_k (a static target):
//! |r_i(t)| ≤ Σ_j a_ij |e_j(t − τ_ij)| / W_i, W_i = Σ_j a_ij + b_i. If every error has
//! decayed as |e_j(s)| ≤ M e^{−λ s} up to t, then
//!
//! |r_i(t)| ≤ M e^{−λ t} · Σ_j a_ij e^{λ τ_ij} / W_i,
//!
//! which stays within the same envelope M e^{−λ t} exactly when Σ_j a_ij (e^{λ τ_ij} − 1) ≤ b_i.
//! With unit weights and every leader pinned that fails once the delay grows (ten leaders,
//! τ = 1 s: Σ_j (e^{λ τ} − 1) = 9 · 0.42 = 3.8 > 1 at λ = 0.35 /s), and the envelope then decays
//! per delay only by the row's share of its neighbours, d_i / (d_i + b_i) = 0.9: the creep of
//! Fig. 8 under delay. Scaling the row's neighbour terms by one factor
//!
//! α_i = min(1, b_i / Σ_j (e^{λ τ_ij} − 1))
//!
//! keeps the condition with equality, so a pinned row's error decays at least at the rate λ
//! whatever the delays, and α_i = 1 (the paper's law, unchanged) wherever the delays are short
//! enough not to need it. Unpinned rows (b_i = 0) keep α_i = 1: they have no anchor to lean on.
//! The bound is for the limit in which each leader reaches its row's fixed point faster than
//! λ; the derivation, what the finite gain adds and the measurements are in docs/delay.md.

/// The rate λ (1/s) a pinned leader's error is kept decaying at by default: slow enough that
/// α_i = 1 up to delays of about 0.3 s for ten leaders, fast enough to settle `rescue10` well
/// within a minute at 5 s of delay.
pub const DEFAULT_DELAY_RATE: f64 = 0.35;

/// α_i: the weight of every neighbour term of a row pinned with weight `pinning` (b_i), whose
/// neighbours' states are `ages_s` old (s), for the decay rate `rate` (λ, 1/s). 1 for an
/// unpinned row, for no neighbours and for ages short enough that the paper's weights already
/// keep the rate.
pub fn neighbour_weight(pinning: f64, ages_s: impl IntoIterator<Item = f64>, rate: f64) -> f64 {
    if pinning <= 0.0 {
        return 1.0;
    }
    let excess: f64 = ages_s.into_iter().map(|age| (rate * age).exp_m1()).sum();
    if excess > pinning && excess.is_finite() {
        pinning / excess
    } else if excess.is_finite() {
        1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_delay_or_pinning_the_weight_is_the_papers() {
        assert_eq!(neighbour_weight(1.0, [], 0.35), 1.0);
        assert_eq!(neighbour_weight(1.0, [0.0; 9], 0.35), 1.0);
        // One tick of 10 ms per neighbour, even with 90 neighbours: 90 (e^0.0035 − 1) = 0.32.
        assert_eq!(neighbour_weight(1.0, [0.01; 90], 0.35), 1.0);
        // An unpinned row has nothing to lean on.
        assert_eq!(neighbour_weight(0.0, [5.0; 9], 0.35), 1.0);
    }

    #[test]
    fn a_long_delay_scales_the_neighbours_so_the_row_keeps_its_rate() {
        let (rate, tau) = (0.35, 2.0);
        let alpha = neighbour_weight(1.0, [tau; 9], rate);
        assert!((alpha - 1.0 / (9.0 * (rate * tau).exp_m1())).abs() < 1e-15);
        // The row's share of its neighbours per delay is then e^{−λ τ}: the envelope's decay.
        let share = 9.0 * alpha / (9.0 * alpha + 1.0);
        assert!((share - (-rate * tau).exp()).abs() < 1e-12, "{share}");
        // Neighbours of different ages: the condition Σ_j α (e^{λ τ_j} − 1) = b holds.
        let ages = [0.01, 0.5, 3.0, 1.0];
        let alpha = neighbour_weight(1.0, ages, rate);
        let kept: f64 = ages.iter().map(|a| alpha * (rate * a).exp_m1()).sum();
        assert!((kept - 1.0).abs() < 1e-12, "{kept}");
        // The weight falls as the delay grows.
        assert!(neighbour_weight(1.0, [5.0; 9], rate) < neighbour_weight(1.0, [3.0; 9], rate));
    }

    #[test]
    fn an_absurd_age_drops_the_neighbours_instead_of_poisoning_the_row() {
        assert_eq!(neighbour_weight(1.0, [f64::INFINITY], 0.35), 0.0);
        assert_eq!(neighbour_weight(1.0, [1e300], 0.35), 0.0);
    }
}
