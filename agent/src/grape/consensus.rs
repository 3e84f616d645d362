//! One leader's GRAPE state machine (Algorithm 1): its message M^i = (Π^i, σ^i, τ^i), the flag
//! ok^i, the local decision (lines 4–12) and the local consensus over received messages
//! (lines 15–20).

use super::partition::Partition;
use super::utility::ClusteringProblem;

/// σ^i, the number of times a partition has evolved (one unilateral move or edit each).
pub type EvolutionCount = u32;

/// Whether the header (σ^j, τ^j) beats (σ^i, τ^i) (Algorithm 1, line 16).
pub(super) fn outranks(evolution: EvolutionCount, stamp: f64, than: (EvolutionCount, f64)) -> bool {
    evolution > than.0 || (evolution == than.0 && stamp > than.1)
}

/// Leader i's local state of Algorithm 1: Π^i, σ^i, τ^i and ok^i.
///
/// Randomness is supplied by the caller (`draw_stamp`), so a run is reproducible from its seed.
/// Cloning is cheap: the partition is shared until one side changes it.
#[derive(Clone, Debug)]
pub struct GrapeState {
    slot: usize,
    partition: Partition,
    evolution: EvolutionCount,
    stamp: f64,
    satisfied: bool,
    /// How many times Π^i has changed, so that what is derived from it can be kept until then.
    revision: u64,
}

impl GrapeState {
    /// Algorithm 1, lines 1–2, for the leader in `slot` of `n_leaders`: every cluster empty,
    /// σ^i = 0, τ^i = 0, not satisfied.
    pub fn new(slot: usize, n_leaders: usize) -> GrapeState {
        GrapeState {
            slot,
            partition: Partition::new(n_leaders),
            evolution: 0,
            stamp: 0.0,
            satisfied: false,
            revision: 0,
        }
    }

    /// This leader's slot.
    pub fn slot(&self) -> usize {
        self.slot
    }

    /// Π^i, the partition as this leader knows it.
    pub fn partition(&self) -> &Partition {
        &self.partition
    }

    /// σ^i, the evolution count of Π^i.
    pub fn evolution(&self) -> EvolutionCount {
        self.evolution
    }

    /// τ^i in [0, 1], the random stamp drawn at Π^i's last evolution.
    pub fn stamp(&self) -> f64 {
        self.stamp
    }

    /// How many times Π^i has changed since [`GrapeState::new`]: equal revisions of one state
    /// mean the same partition.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// ok^i: whether this leader has examined Π^i since it last changed.
    pub fn satisfied(&self) -> bool {
        self.satisfied
    }

    /// Algorithm 1, lines 4–12: unless satisfied, move to the best cluster under Π^i
    /// ([`ClusteringProblem::best_cluster`]); if that changes the cluster, σ^i += 1 (saturating)
    /// and τ^i = `draw_stamp()`. Then satisfied. Returns whether the leader moved.
    ///
    /// # Panics
    /// If this leader's slot is not a leader of `problem` (a caller's bookkeeping error: the
    /// problem must have one leader per partition slot).
    pub fn decide(
        &mut self,
        problem: &ClusteringProblem,
        draw_stamp: &mut dyn FnMut() -> f64,
    ) -> bool {
        if self.satisfied {
            return false;
        }
        self.satisfied = true;
        let best = problem.best_cluster(self.slot, &self.partition);
        if best == problem.cluster_of(self.slot, &self.partition) {
            return false;
        }
        self.partition.move_to(self.slot, best);
        self.revision += 1;
        self.evolve(draw_stamp);
        true
    }

    /// Algorithm 1, lines 16–19, for one received message (σ^j, τ^j, Π^j): adopt it if σ^j > σ^i,
    /// or σ^j = σ^i and τ^j > τ^i, and clear ok^i. Only the header is compared until then; the
    /// partition is copied only on adoption. A message whose partition has another number of
    /// slots, or whose stamp is not finite, is ignored. Entries are not range-checked here (the
    /// wire checks them); an entry naming no target counts as no cluster in every computation.
    /// Returns whether the message was adopted.
    pub fn consider(&mut self, evolution: EvolutionCount, stamp: f64, partition: &[u16]) -> bool {
        if !self.accepts(evolution, stamp, partition.len()) {
            return false;
        }
        self.partition.assign(partition);
        self.revision += 1;
        self.adopt_header(evolution, stamp);
        true
    }

    /// [`GrapeState::consider`] for a message whose partition is already a [`Partition`] (an
    /// in-process peer): same rule, but adoption shares the partition instead of copying it.
    pub fn consider_partition(
        &mut self,
        evolution: EvolutionCount,
        stamp: f64,
        partition: &Partition,
    ) -> bool {
        if !self.accepts(evolution, stamp, partition.len()) {
            return false;
        }
        self.partition.clone_from(partition);
        self.revision += 1;
        self.adopt_header(evolution, stamp);
        true
    }

    /// Re-clustering (Remarks 4 and 7): apply `change` to Π^i (a gone leader moved out of every
    /// cluster, a joining leader's slot added with [`Partition::grow`]), then σ^i += 1, a new τ^i,
    /// and ok^i cleared, so that this leader re-decides and the consensus carries the edit.
    /// A competing partition with a higher header may still win; whoever then sees the change
    /// again (it still names a gone leader, say) edits again.
    pub fn edit(
        &mut self,
        change: impl FnOnce(&mut Partition),
        draw_stamp: &mut dyn FnMut() -> f64,
    ) {
        change(&mut self.partition);
        self.revision += 1;
        self.evolve(draw_stamp);
        self.satisfied = false;
    }

    fn evolve(&mut self, draw_stamp: &mut dyn FnMut() -> f64) {
        self.evolution = self.evolution.saturating_add(1);
        self.stamp = draw_stamp();
    }

    fn accepts(&self, evolution: EvolutionCount, stamp: f64, len: usize) -> bool {
        stamp.is_finite()
            && len == self.partition.len()
            && outranks(evolution, stamp, (self.evolution, self.stamp))
    }

    fn adopt_header(&mut self, evolution: EvolutionCount, stamp: f64) {
        (self.evolution, self.stamp) = (evolution, stamp);
        self.satisfied = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grape::utility::{LeaderWeights, UtilityModel};

    fn state_with(evolution: EvolutionCount, stamp: f64) -> GrapeState {
        let partition = Partition::from_slice(&[0, 1, 0], 2).expect("entries in range");
        GrapeState {
            slot: 0,
            partition,
            evolution,
            stamp,
            satisfied: true,
            revision: 0,
        }
    }

    fn line_problem() -> ClusteringProblem {
        ClusteringProblem {
            leaders: vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]],
            targets: vec![[0.0, 1.0], [2.0, 1.0]],
            importance: vec![10.0, 10.0],
            utility: UtilityModel::eq3_uniform(3, LeaderWeights::UNIT),
        }
    }

    #[test]
    fn a_greater_evolution_wins_whatever_the_stamp() {
        let mut s = state_with(5, 0.9);
        assert!(s.consider(6, 0.1, &[1, 1, 1]));
        assert_eq!((s.evolution(), s.stamp()), (6, 0.1));
        assert_eq!(s.partition().as_slice(), &[1, 1, 1]);
        assert_eq!(s.partition().sizes(2), vec![0, 3]);
        assert!(!s.satisfied(), "adoption clears ok^i");
    }

    #[test]
    fn equal_evolution_is_settled_by_the_larger_stamp() {
        let mut s = state_with(5, 0.5);
        assert!(
            !s.consider(5, 0.5, &[1, 1, 1]),
            "an equal header is not adopted"
        );
        assert!(!s.consider(5, 0.4, &[1, 1, 1]));
        assert!(s.satisfied());
        assert!(s.consider(5, 0.6, &[1, 1, 1]));
        assert_eq!((s.evolution(), s.stamp()), (5, 0.6));
        assert!(!s.satisfied());
    }

    #[test]
    fn a_smaller_evolution_loses_and_bad_messages_are_ignored() {
        let mut s = state_with(5, 0.5);
        assert!(!s.consider(4, 0.99, &[1, 1, 1]));
        assert!(!s.consider(9, 0.9, &[1, 1]), "wrong number of slots");
        assert!(!s.consider(9, f64::NAN, &[1, 1, 1]), "stamp not finite");
        assert_eq!(s.partition().as_slice(), &[0, 1, 0]);
        assert!(s.satisfied());
        assert_eq!(s.revision(), 0, "nothing was adopted");
        let other = Partition::from_slice(&[1, 0, 1], 2).expect("entries in range");
        assert!(!s.consider_partition(5, 0.1, &other));
        assert!(s.consider_partition(5, 0.7, &other));
        assert_eq!(s.partition(), &other);
        assert_eq!(s.partition().sizes(2), vec![1, 2]);
        assert_eq!(s.revision(), 1);
    }

    #[test]
    fn decide_moves_to_the_best_cluster_once_and_edit_reopens_it() {
        let problem = line_problem();
        let mut s = GrapeState::new(2, 3);
        assert!(
            s.decide(&problem, &mut || 0.25),
            "from the void to the nearer target"
        );
        assert_eq!(s.partition().cluster_of(2), Some(1));
        assert_eq!((s.evolution(), s.stamp(), s.satisfied()), (1, 0.25, true));
        assert!(
            !s.decide(&problem, &mut || 0.75),
            "satisfied: no new decision"
        );
        s.edit(|p| p.move_to(2, None), &mut || 0.5);
        assert_eq!((s.evolution(), s.stamp(), s.satisfied()), (2, 0.5, false));
        assert!(s.decide(&problem, &mut || 0.125));
        assert_eq!(s.partition().cluster_of(2), Some(1));
        assert_eq!(s.evolution(), 3);
        s.edit(|p| p.move_to(1, Some(1)), &mut || 0.3);
        assert!(
            s.decide(&problem, &mut || 0.9),
            "sharing target 1 is now worth less than target 0"
        );
        assert_eq!(s.partition().cluster_of(2), Some(0));
        assert_eq!((s.evolution(), s.stamp(), s.satisfied()), (5, 0.9, true));
        assert_eq!(s.revision(), 5, "three moves and two edits");
        assert!(!s.decide(&problem, &mut || 0.1));
        s.satisfied = false;
        assert!(!s.decide(&problem, &mut || 0.1), "already at its best");
        assert_eq!(s.revision(), 5, "a decision that stays changes nothing");
    }
}
