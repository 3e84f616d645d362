//! Properties of a partition: Nash stability (Definition 1), the aggregate utility J (eq. 4),
//! the suboptimality lower bound of Theorem 1 (eq. 6) and, for small problems, the optimum J*
//! by exhaustive search.

use super::partition::Partition;
use super::utility::{ClusteringProblem, ProblemError};

/// Relative tolerance for "a leader gains by moving": the alternative must beat the current
/// utility by more than `RELATIVE_TOLERANCE · max(|current|, |alternative|)`. The two utilities
/// are computed by the same formula with different sizes, so only a few ulps of rounding
/// (relative error about 1e-16 each) can separate two values that are equal in exact arithmetic.
pub const RELATIVE_TOLERANCE: f64 = 1e-12;

/// The largest number of partitions [`brute_force_optimum`] enumerates.
pub const BRUTE_FORCE_LIMIT: u64 = 1 << 24;

fn gains(alternative: f64, current: f64) -> bool {
    if current == f64::NEG_INFINITY {
        return alternative > current;
    }
    alternative - current > RELATIVE_TOLERANCE * alternative.abs().max(current.abs())
}

/// Definition 1: whether no leader gains by moving to any other cluster (the size of that
/// cluster counting the leader itself) or, with the demo's reward, to the void task (worth 0).
/// A partition with another number of slots than the problem has leaders is not stable.
pub fn is_nash_stable(problem: &ClusteringProblem, partition: &Partition) -> bool {
    if partition.len() != problem.n_leaders() {
        return false;
    }
    (0..problem.n_leaders()).all(|i| {
        let current = problem.current_utility(i, partition);
        let own = problem.cluster_of(i, partition);
        let void = problem.utility.void_utility().filter(|_| own.is_some());
        let to_clusters = (0..problem.n_targets())
            .filter(|&k| Some(k) != own)
            .map(|k| problem.utility(i, k, partition.size(k) + 1));
        !void
            .into_iter()
            .chain(to_clusters)
            .any(|alt| gains(alt, current))
    })
}

/// Eq. (4): J = Σ_i Ω_iΠ(i), each leader's utility in its own cluster
/// ([`ClusteringProblem::current_utility`]; −∞ under eq. 3 if a leader is in no cluster).
pub fn aggregate_utility(problem: &ClusteringProblem, partition: &Partition) -> f64 {
    (0..problem.n_leaders())
        .map(|i| problem.current_utility(i, partition))
        .sum()
}

/// The loss term of Theorem 1 (eq. 12), the sum in the denominator of eq. (6):
/// Σ_k max_{i ∈ L, q <= |L|} q · (Ω̃_ik\[q\] − Ω_ik), over every target k, with Ω̃_ik\[q\] the
/// utility at cluster size q and Ω_ik the utility leader i would get in cluster k under
/// `partition`, at size |V_k ∪ {i}| (the Ω_ik* of the Nash inequality, eq. 7). Each maximum is
/// at least its q = 1 term, which is >= 0 because both utilities fall with the cluster size.
pub fn suboptimality_loss(problem: &ClusteringProblem, partition: &Partition) -> f64 {
    (0..problem.n_targets())
        .map(|k| {
            (0..problem.n_leaders())
                .map(|i| problem.max_scaled_gap(i, k, problem.size_with(i, k, partition)))
                .fold(0.0, f64::max)
        })
        .sum()
}

/// Theorem 1, eq. (6): ρ = Ĵ / (Ĵ + loss), a lower bound on Ĵ / J* when `partition` is Nash
/// stable. `None` when Ĵ is not positive and finite, where the ratio says nothing.
pub fn suboptimality_bound(problem: &ClusteringProblem, partition: &Partition) -> Option<f64> {
    let j = aggregate_utility(problem, partition);
    (j.is_finite() && j > 0.0).then(|| j / (j + suboptimality_loss(problem, partition)))
}

/// J* and a partition attaining it, by enumerating every assignment: p^n partitions under
/// eq. (3), (p + 1)^n with the demo's void task. The first maximum in enumeration order is
/// returned. Refused above [`BRUTE_FORCE_LIMIT`] partitions.
pub fn brute_force_optimum(problem: &ClusteringProblem) -> Result<(Partition, f64), ProblemError> {
    let n = problem.n_leaders();
    let mut options: Vec<Option<usize>> = (0..problem.n_targets()).map(Some).collect();
    if problem.utility.void_utility().is_some() || options.is_empty() {
        options.push(None);
    }
    let combinations = u32::try_from(n)
        .ok()
        .and_then(|n| (options.len() as u64).checked_pow(n))
        .unwrap_or(u64::MAX);
    if combinations > BRUTE_FORCE_LIMIT {
        return Err(ProblemError::TooLargeForBruteForce {
            combinations,
            limit: BRUTE_FORCE_LIMIT,
        });
    }
    let mut digits = vec![0usize; n];
    let mut partition = Partition::new(n);
    for slot in 0..n {
        partition.move_to(slot, options[0]);
    }
    let mut best = (partition.clone(), aggregate_utility(problem, &partition));
    // Odometer over the digits: each step changes the lowest digits, like counting.
    while let Some(slot) = digits.iter().position(|&d| d + 1 < options.len()) {
        for (lower, digit) in digits[..slot].iter_mut().enumerate() {
            *digit = 0;
            partition.move_to(lower, options[0]);
        }
        digits[slot] += 1;
        partition.move_to(slot, options[digits[slot]]);
        let j = aggregate_utility(problem, &partition);
        if j > best.1 {
            best.0.clone_from(&partition);
            best.1 = j;
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grape::utility::{LeaderWeights, UtilityModel};

    fn two_by_two() -> ClusteringProblem {
        ClusteringProblem {
            leaders: vec![[0.0, 0.0], [10.0, 0.0]],
            targets: vec![[0.0, 1.0], [10.0, 1.0]],
            importance: vec![10.0, 10.0],
            utility: UtilityModel::eq3_uniform(2, LeaderWeights::UNIT),
        }
    }

    #[test]
    fn nash_stability_follows_definition_1() {
        let problem = two_by_two();
        let apart = Partition::from_slice(&[0, 1], 2).expect("in range");
        let crossed = Partition::from_slice(&[1, 0], 2).expect("in range");
        let partial = Partition::from_slice(&[0, Partition::VOID], 2).expect("in range");
        assert!(is_nash_stable(&problem, &apart));
        assert!(!is_nash_stable(&problem, &crossed));
        assert!(
            !is_nash_stable(&problem, &partial),
            "eq. 3 has no void option"
        );
        assert_eq!(aggregate_utility(&problem, &apart), 18.0);
        assert_eq!(aggregate_utility(&problem, &partial), f64::NEG_INFINITY);
        assert_eq!(suboptimality_bound(&problem, &partial), None);
    }

    #[test]
    fn brute_force_finds_the_optimum_and_refuses_huge_searches() {
        let problem = two_by_two();
        let (best, j) = brute_force_optimum(&problem).expect("4 partitions");
        assert_eq!(best.as_slice(), &[0, 1]);
        assert_eq!(j, 18.0);
        let big = ClusteringProblem {
            leaders: vec![[0.0, 0.0]; 40],
            utility: UtilityModel::eq3_uniform(40, LeaderWeights::UNIT),
            ..problem
        };
        assert!(matches!(
            brute_force_optimum(&big),
            Err(ProblemError::TooLargeForBruteForce { .. })
        ));
    }
}
