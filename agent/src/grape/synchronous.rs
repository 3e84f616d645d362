//! Algorithm 1 run for all leaders at once in synchronous rounds, in one process: the reference
//! that tests and benchmarks GRAPE's convergence without a network.
//!
//! Round r: every leader runs its decision (lines 4–12), then considers (lines 15–20), in
//! ascending neighbour order, the messages its neighbours held at the start of round r. A message
//! sent in round r is therefore seen in round r + 1, as the runtime delivers a message stamped
//! at tick k at tick k + 1 or later.

use broker_free_net::seeded::{Purpose, unit};

use super::consensus::{EvolutionCount, GrapeState, outranks};
use super::partition::Partition;
use super::stability::is_nash_stable;
use super::utility::{ClusteringProblem, ProblemError};

/// Why a synchronous run cannot start.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum RunError {
    /// The problem is not valid.
    #[error("invalid clustering problem: {0}")]
    Problem(#[from] ProblemError),
    /// There is not one neighbour list per leader.
    #[error("{got} neighbour lists for {expected} leaders")]
    NeighbourCount {
        /// The number of leaders.
        expected: usize,
        /// The number of lists.
        got: usize,
    },
    /// A neighbour list names a leader that does not exist.
    #[error("leader {leader} lists neighbour {neighbour}, but there are {n_leaders} leaders")]
    NeighbourOutOfRange {
        /// The leader whose list is wrong.
        leader: usize,
        /// The bad entry.
        neighbour: usize,
        /// The number of leaders.
        n_leaders: usize,
    },
}

/// How a synchronous run of Algorithm 1 ended.
#[derive(Clone, Debug, PartialEq)]
pub struct GrapeOutcome {
    /// The agreed partition, or leader 0's if the leaders did not agree.
    pub partition: Partition,
    /// The number of rounds executed.
    pub rounds: usize,
    /// max_i σ^i at the end.
    pub max_evolution: EvolutionCount,
    /// Whether every leader ended satisfied, holding the same partition.
    pub agreed: bool,
    /// Whether `partition` is Nash stable (Definition 1).
    pub nash_stable: bool,
}

/// τ for leader `slot`'s `index`-th draw: a pure function of (seed, slot, index), uniform in
/// [0, 1) with 53 bits.
fn stamp_draw(seed: u64, slot: usize, index: u64) -> f64 {
    unit(&[seed, Purpose::GrapeStamp.key(), slot as u64, index])
}

/// The neighbour lists sorted, without duplicates or the leader itself, after checking them.
fn sorted_neighbours(neighbours: &[Vec<usize>], n: usize) -> Result<Vec<Vec<usize>>, RunError> {
    if neighbours.len() != n {
        return Err(RunError::NeighbourCount {
            expected: n,
            got: neighbours.len(),
        });
    }
    neighbours
        .iter()
        .enumerate()
        .map(|(leader, list)| {
            if let Some(&neighbour) = list.iter().find(|&&j| j >= n) {
                return Err(RunError::NeighbourOutOfRange {
                    leader,
                    neighbour,
                    n_leaders: n,
                });
            }
            let mut sorted: Vec<usize> = list.iter().copied().filter(|&j| j != leader).collect();
            sorted.sort_unstable();
            sorted.dedup();
            Ok(sorted)
        })
        .collect()
}

/// The end of a round: `Some(agreed)` if all leaders are satisfied and either hold the same
/// partition or changed nothing in this round (then the next round would see the same messages
/// and change nothing either), `None` to go on.
fn finished(states: &[GrapeState], changed: &[bool]) -> Option<bool> {
    let first = states.first()?;
    if !states.iter().all(GrapeState::satisfied) {
        return None;
    }
    let agreed = states.iter().all(|s| s.partition() == first.partition());
    (agreed || !changed.contains(&true)).then_some(agreed)
}

/// Runs Algorithm 1 for all leaders of `problem` on the communication graph `neighbours` (one
/// list per leader slot; lists are used in ascending order whatever their order here) until
/// every leader is satisfied and holds the same partition, or for at most `max_rounds` rounds.
/// Stamps τ are drawn from (seed, slot, draw index) only, so a run is a pure function of its
/// inputs.
pub fn run_synchronous(
    problem: &ClusteringProblem,
    neighbours: &[Vec<usize>],
    seed: u64,
    max_rounds: usize,
) -> Result<GrapeOutcome, RunError> {
    problem.validate()?;
    let n = problem.n_leaders();
    let neighbours = sorted_neighbours(neighbours, n)?;
    let mut states: Vec<GrapeState> = (0..n).map(|i| GrapeState::new(i, n)).collect();
    // The messages of the current round: every leader's state at the start of the round.
    let mut sent = states.clone();
    let mut draws = vec![0u64; n];
    let mut changed = vec![false; n];
    let mut rounds = 0;
    let mut agreed = n == 0;
    while rounds < max_rounds && !agreed {
        rounds += 1;
        for (i, state) in states.iter_mut().enumerate() {
            let count = &mut draws[i];
            changed[i] = state.decide(problem, &mut || {
                *count += 1;
                stamp_draw(seed, i, *count)
            });
        }
        for (i, state) in states.iter_mut().enumerate() {
            // Considering the messages one by one in ascending order ends with the first of the
            // highest headers if it beats this leader's own, so only that one is offered.
            let header = |j: usize| (sent[j].evolution(), sent[j].stamp());
            let newest = neighbours[i].iter().copied().reduce(|best, j| {
                let (evolution, stamp) = header(j);
                if outranks(evolution, stamp, header(best)) {
                    j
                } else {
                    best
                }
            });
            if let Some(m) = newest.map(|j| &sent[j]) {
                changed[i] |= state.consider_partition(m.evolution(), m.stamp(), m.partition());
            }
        }
        for i in (0..n).filter(|&i| changed[i]) {
            sent[i].clone_from(&states[i]);
        }
        match finished(&states, &changed) {
            Some(true) => agreed = true,
            Some(false) => break,
            None => {}
        }
    }
    let partition = states
        .first()
        .map_or_else(|| Partition::new(0), |s| s.partition().clone());
    Ok(GrapeOutcome {
        nash_stable: is_nash_stable(problem, &partition),
        max_evolution: states.iter().map(GrapeState::evolution).max().unwrap_or(0),
        partition,
        rounds,
        agreed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grape::utility::{LeaderWeights, UtilityModel};

    fn problem(n: usize) -> ClusteringProblem {
        ClusteringProblem {
            leaders: (0..n).map(|i| [i as f64, 0.0]).collect(),
            targets: vec![[0.0, 5.0], [n as f64, 5.0]],
            importance: vec![30.0, 60.0],
            utility: UtilityModel::eq3_uniform(n, LeaderWeights::UNIT),
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_run_and_another_seed_other_draws() {
        let line: Vec<Vec<usize>> = (0..12usize)
            .map(|i| {
                [i.wrapping_sub(1), i + 1]
                    .into_iter()
                    .filter(|&j| j < 12)
                    .collect()
            })
            .collect();
        let a = run_synchronous(&problem(12), &line, 7, 10_000).expect("valid run");
        let b = run_synchronous(&problem(12), &line, 7, 10_000).expect("valid run");
        assert_eq!(a, b);
        assert!(a.agreed && a.nash_stable);
        assert_ne!(stamp_draw(7, 3, 1), stamp_draw(8, 3, 1));
        assert_ne!(stamp_draw(7, 3, 1), stamp_draw(7, 4, 1));
        assert_ne!(stamp_draw(7, 3, 1), stamp_draw(7, 3, 2));
    }

    #[test]
    fn bad_graphs_are_refused() {
        assert_eq!(
            run_synchronous(&problem(3), &[vec![1], vec![0]], 1, 10),
            Err(RunError::NeighbourCount {
                expected: 3,
                got: 2
            })
        );
        assert_eq!(
            run_synchronous(&problem(2), &[vec![1], vec![2]], 1, 10),
            Err(RunError::NeighbourOutOfRange {
                leader: 1,
                neighbour: 2,
                n_leaders: 2
            })
        );
    }

    #[test]
    fn a_disconnected_graph_does_not_agree() {
        let none = vec![Vec::new(); 6];
        let outcome = run_synchronous(&problem(6), &none, 3, 1_000).expect("valid run");
        assert!(
            !outcome.agreed,
            "every leader decides alone on its own partition"
        );
        assert!(outcome.rounds < 1_000, "a frozen disagreement ends the run");
    }
}
