//! What a leader gains from a cluster: the clustering problem (leaders, targets, importances)
//! and the utility model, either the paper's eq. (3) or the logarithmic reward of the original
//! GRAPE demo (Jang et al., T-RO 2018), which also has a void task.

use super::partition::Partition;

/// The weights of eq. (3) for one leader: w_r^i scales the shared importance, w_d^i the distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeaderWeights {
    /// w_r^i > 0.
    pub reward: f64,
    /// w_d^i > 0 (per metre).
    pub distance: f64,
}

impl LeaderWeights {
    /// w_r = w_d = 1: every term of eq. (3) counted once.
    pub const UNIT: LeaderWeights = LeaderWeights {
        reward: 1.0,
        distance: 1.0,
    };
}

/// The utility Ω_ik that leader i gets from the cluster of target k.
#[derive(Clone, Debug, PartialEq)]
pub enum UtilityModel {
    /// Eq. (3): Ω_ik = w_r^i r_k / |V_k ∪ {i}| − w_d^i d_ik, with one weight pair per leader slot.
    /// Every leader must be in a cluster: there is no void option.
    Eq3 {
        /// (w_r^i, w_d^i) per leader slot.
        weights: Vec<LeaderWeights>,
    },
    /// The GRAPE demo's `Logarithm_reward`:
    /// u_i(k, q) = max(0, r_k / log2(n/m + 1) · log2(q + 1) / q − d_ik), n leaders, m targets,
    /// q = |V_k ∪ {i}|. A leader may instead take the void task, worth 0.
    GrapeLog,
}

impl UtilityModel {
    /// Eq. (3) with the same `weights` for each of `n_leaders` leaders.
    pub fn eq3_uniform(n_leaders: usize, weights: LeaderWeights) -> UtilityModel {
        UtilityModel::Eq3 {
            weights: vec![weights; n_leaders],
        }
    }

    /// The utility of belonging to no cluster: `Some(0.0)` for the demo's void task, `None` for
    /// eq. (3), where staying out is not an option.
    pub fn void_utility(&self) -> Option<f64> {
        match self {
            UtilityModel::Eq3 { .. } => None,
            UtilityModel::GrapeLog => Some(0.0),
        }
    }
}

/// Why a clustering problem cannot be used.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ProblemError {
    /// Two lists that must have one entry each per leader or per target differ in length.
    #[error("{what} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// Which list.
        what: &'static str,
        /// The length it must have.
        expected: usize,
        /// The length it has.
        got: usize,
    },
    /// A position, importance or weight is NaN or infinite.
    #[error("{what}[{index}] is not finite")]
    NonFinite {
        /// Which list.
        what: &'static str,
        /// The entry.
        index: usize,
    },
    /// An importance or weight that must be positive (eq. 3: r_k, w_r^i, w_d^i > 0) is not, or a
    /// demo reward is negative.
    #[error("{what}[{index}] = {value} is out of range")]
    OutOfRange {
        /// Which list.
        what: &'static str,
        /// The entry.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// More targets than a partition entry can name.
    #[error("{0} targets, at most {max} fit in a partition entry", max = usize::from(Partition::VOID))]
    TooManyTargets(usize),
    /// An exhaustive search over every partition would be too long.
    #[error("{combinations} partitions to enumerate, more than the limit of {limit}")]
    TooLargeForBruteForce {
        /// The number of partitions (saturated at `u64::MAX`).
        combinations: u64,
        /// The largest number accepted.
        limit: u64,
    },
}

/// A clustering problem: the leaders' positions, the targets' positions x_k and importances r_k,
/// and the utility model. Fields are public so positions can be updated in place every tick
/// (targets move); call [`ClusteringProblem::validate`] after changing them from outside data.
#[derive(Clone, Debug, PartialEq)]
pub struct ClusteringProblem {
    /// Leader positions, indexed by leader slot.
    pub leaders: Vec<[f64; 2]>,
    /// Target positions, indexed by target.
    pub targets: Vec<[f64; 2]>,
    /// r_k, the importance (the demo: reward) of each target.
    pub importance: Vec<f64>,
    /// Which utility the leaders maximise.
    pub utility: UtilityModel,
}

/// The index and value of the first item that `ok` rejects.
fn first_bad<T: Copy>(
    items: impl Iterator<Item = T>,
    ok: impl Fn(T) -> bool,
) -> Option<(usize, T)> {
    items.enumerate().find(|&(_, v)| !ok(v))
}

/// Rejects a non-finite value first, then one outside the range `accept` allows.
fn check_values(
    what: &'static str,
    values: impl Iterator<Item = f64> + Clone,
    accept: impl Fn(f64) -> bool,
) -> Result<(), ProblemError> {
    if let Some((index, _)) = first_bad(values.clone(), f64::is_finite) {
        return Err(ProblemError::NonFinite { what, index });
    }
    first_bad(values, accept).map_or(Ok(()), |(index, value)| {
        Err(ProblemError::OutOfRange { what, index, value })
    })
}

fn check_points(what: &'static str, points: &[[f64; 2]]) -> Result<(), ProblemError> {
    first_bad(points.iter(), |p| p.iter().all(|v| v.is_finite())).map_or(Ok(()), |(index, _)| {
        Err(ProblemError::NonFinite { what, index })
    })
}

impl ClusteringProblem {
    /// |L|, the number of leader slots.
    pub fn n_leaders(&self) -> usize {
        self.leaders.len()
    }

    /// p, the number of targets.
    pub fn n_targets(&self) -> usize {
        self.targets.len()
    }

    /// Checks lengths (one importance per target, one weight pair per leader), finiteness, and
    /// ranges: r_k, w_r^i, w_d^i > 0 for eq. (3); r_k >= 0 for the demo's reward.
    pub fn validate(&self) -> Result<(), ProblemError> {
        if self.importance.len() != self.targets.len() {
            return Err(ProblemError::LengthMismatch {
                what: "importance",
                expected: self.targets.len(),
                got: self.importance.len(),
            });
        }
        if self.targets.len() >= usize::from(Partition::VOID) {
            return Err(ProblemError::TooManyTargets(self.targets.len()));
        }
        check_points("leaders", &self.leaders)?;
        check_points("targets", &self.targets)?;
        let importance = self.importance.iter().copied();
        match &self.utility {
            UtilityModel::Eq3 { weights } => {
                if weights.len() != self.leaders.len() {
                    return Err(ProblemError::LengthMismatch {
                        what: "weights",
                        expected: self.leaders.len(),
                        got: weights.len(),
                    });
                }
                let positive = |v: f64| v > 0.0;
                check_values("importance", importance, positive)?;
                check_values("reward weights", weights.iter().map(|w| w.reward), positive)?;
                check_values(
                    "distance weights",
                    weights.iter().map(|w| w.distance),
                    positive,
                )
            }
            UtilityModel::GrapeLog => check_values("importance", importance, |v| v >= 0.0),
        }
    }

    /// d_ik, the Euclidean distance between leader `slot` and target `k`.
    pub fn distance(&self, slot: usize, k: usize) -> f64 {
        let (a, x) = (self.leaders[slot], self.targets[k]);
        let (dx, dy) = (x[0] - a[0], x[1] - a[1]);
        (dx * dx + dy * dy).sqrt()
    }

    /// Ω_ik with |V_k ∪ {i}| = `size_with_self` (eq. 3, or the demo's logarithmic reward). That
    /// size counts leader i itself, so it is at least 1 (0 is read as 1).
    ///
    /// # Panics
    /// If `slot` or `k` is out of range, or (eq. 3) there are fewer weights than leaders, which
    /// [`ClusteringProblem::validate`] rules out.
    pub fn utility(&self, slot: usize, k: usize, size_with_self: usize) -> f64 {
        let q = size_with_self.max(1) as f64;
        let d = self.distance(slot, k);
        let r = self.importance[k];
        match &self.utility {
            UtilityModel::Eq3 { weights } => {
                let w = weights[slot];
                w.reward * r / q - w.distance * d
            }
            UtilityModel::GrapeLog => {
                let scale = (self.n_leaders() as f64 / self.n_targets() as f64 + 1.0).log2();
                (r / scale * (q + 1.0).log2() / q - d).max(0.0)
            }
        }
    }

    /// Π(i) for this problem: the cluster of leader `slot`, or `None`. An entry that names no
    /// target of this problem (a peer's bad partition) counts as no cluster.
    pub fn cluster_of(&self, slot: usize, partition: &Partition) -> Option<usize> {
        partition.cluster_of(slot).filter(|&k| k < self.n_targets())
    }

    /// |V_k ∪ {i}| under `partition`: the size leader `slot` would see in the cluster of `k`.
    pub fn size_with(&self, slot: usize, k: usize, partition: &Partition) -> usize {
        let member = self.cluster_of(slot, partition) == Some(k);
        partition.size(k) + usize::from(!member)
    }

    /// Ω_iΠ(i): what leader `slot` gets in its own cluster under `partition`. A leader in no
    /// cluster gets the void utility: 0 for the demo, −∞ for eq. (3), which has no void
    /// option, so such a partition is worse than any assignment and is never Nash stable.
    pub fn current_utility(&self, slot: usize, partition: &Partition) -> f64 {
        match self.cluster_of(slot, partition) {
            Some(k) => self.utility(slot, k, partition.size(k)),
            None => self.utility.void_utility().unwrap_or(f64::NEG_INFINITY),
        }
    }

    /// Algorithm 1, line 5: k* = argmax_k Ω_ik, each size counting leader `slot` itself. On an
    /// exact tie the current cluster is kept, otherwise the lowest index wins. With the demo's
    /// reward the leader goes to the void task (`None`) when the best utility is not positive.
    pub fn best_cluster(&self, slot: usize, partition: &Partition) -> Option<usize> {
        let current = self.cluster_of(slot, partition);
        let mut best: Option<(usize, f64)> = None;
        for k in 0..self.n_targets() {
            let u = self.utility(slot, k, self.size_with(slot, k, partition));
            let better = match best {
                None => true,
                Some((_, b)) => u > b || (u == b && current == Some(k)),
            };
            if better {
                best = Some((k, u));
            }
        }
        match (&self.utility, best) {
            (UtilityModel::GrapeLog, Some((_, u))) if u <= 0.0 => None,
            (_, best) => best.map(|(k, _)| k),
        }
    }

    /// max over q in 1..=|L| of q · (Ω̃_ik\[q\] − Ω_ik), with Ω̃_ik\[q\] the utility at cluster size
    /// q and Ω_ik = the utility at `size_with_self` (one term of eq. 6/12 for one leader).
    ///
    /// Eq. (3): q · (w_r r_k / q − w_d d_ik − Ω_ik) = w_r r_k − q (w_d d_ik + Ω_ik) is linear in
    /// q, so the maximum is at q = 1 or q = |L|. Demo reward: q · Ω̃\[q\] = max(0, a log2(q+1) −
    /// q d) is concave while positive and then 0, and Ω_ik >= 0, so the sequence rises and then
    /// never rises again: the first q whose successor is not larger is the maximum.
    pub(super) fn max_scaled_gap(&self, slot: usize, k: usize, size_with_self: usize) -> f64 {
        let reference = self.utility(slot, k, size_with_self);
        let gap = |q: usize| q as f64 * (self.utility(slot, k, q) - reference);
        let n = self.n_leaders().max(1);
        match &self.utility {
            UtilityModel::Eq3 { .. } => gap(1).max(gap(n)),
            UtilityModel::GrapeLog => {
                let (mut q, mut value) = (1, gap(1));
                while q < n {
                    let next = gap(q + 1);
                    if next <= value {
                        break;
                    }
                    (q, value) = (q + 1, next);
                }
                value
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use broker_free_net::seeded::unit;

    fn random_problem(seed: u64, n: usize, p: usize, utility: UtilityModel) -> ClusteringProblem {
        let mut draws = 0u64;
        let mut point = |scale: f64| {
            draws += 2;
            [
                scale * unit(&[seed, draws]),
                scale * unit(&[seed, draws + 1]),
            ]
        };
        let leaders = (0..n).map(|_| point(300.0)).collect();
        let targets = (0..p).map(|_| point(500.0)).collect();
        let importance = (0..p).map(|k| 20_000.0 * (1.0 + k as f64)).collect();
        ClusteringProblem {
            leaders,
            targets,
            importance,
            utility,
        }
    }

    /// The shortcut in `max_scaled_gap` must equal the maximum over every q (both are computed
    /// from the same utility values, so they agree exactly).
    #[test]
    fn max_scaled_gap_equals_the_exhaustive_maximum_over_q() {
        let n = 40;
        let weights = (0..n)
            .map(|i| LeaderWeights {
                reward: 1.0 + (i % 3) as f64,
                distance: 0.5 + (i % 2) as f64,
            })
            .collect();
        for (seed, model) in [
            (1, UtilityModel::GrapeLog),
            (2, UtilityModel::Eq3 { weights }),
        ] {
            let problem = random_problem(seed, n, 4, model);
            problem.validate().expect("valid problem");
            for slot in 0..n {
                for k in 0..4 {
                    for size in [1, 2, 7, n] {
                        let reference = problem.utility(slot, k, size);
                        let exhaustive = (1..=n)
                            .map(|q| q as f64 * (problem.utility(slot, k, q) - reference))
                            .fold(f64::NEG_INFINITY, f64::max);
                        assert_eq!(problem.max_scaled_gap(slot, k, size), exhaustive);
                    }
                }
            }
        }
    }

    #[test]
    fn best_cluster_keeps_the_current_cluster_on_ties_and_voids_worthless_tasks() {
        let weights = vec![
            LeaderWeights {
                reward: 1.0,
                distance: 1.0
            };
            2
        ];
        let problem = ClusteringProblem {
            leaders: vec![[0.0, 0.0], [0.0, 0.0]],
            targets: vec![[1.0, 0.0], [0.0, 1.0]],
            importance: vec![10.0, 10.0],
            utility: UtilityModel::Eq3 { weights },
        };
        let mut p = Partition::new(2);
        assert_eq!(
            problem.best_cluster(0, &p),
            Some(0),
            "lowest index on a tie"
        );
        p.move_to(0, Some(1));
        assert_eq!(
            problem.best_cluster(0, &p),
            Some(1),
            "current cluster kept on a tie"
        );
        assert_eq!(problem.current_utility(1, &p), f64::NEG_INFINITY);

        let far = ClusteringProblem {
            utility: UtilityModel::GrapeLog,
            targets: vec![[1e6, 0.0], [0.0, 1e6]],
            ..problem
        };
        assert_eq!(far.best_cluster(0, &p), None, "every task worth 0: void");
        assert_eq!(far.current_utility(1, &p), 0.0);
    }

    #[test]
    fn validation_names_the_bad_field() {
        let weights = vec![LeaderWeights {
            reward: 1.0,
            distance: 0.0,
        }];
        let problem = ClusteringProblem {
            leaders: vec![[0.0, 0.0]],
            targets: vec![[1.0, 0.0]],
            importance: vec![1.0],
            utility: UtilityModel::Eq3 { weights },
        };
        assert_eq!(
            problem.validate(),
            Err(ProblemError::OutOfRange {
                what: "distance weights",
                index: 0,
                value: 0.0
            })
        );
        let nan = ClusteringProblem {
            leaders: vec![[0.0, f64::NAN]],
            ..problem.clone()
        };
        assert_eq!(
            nan.validate(),
            Err(ProblemError::NonFinite {
                what: "leaders",
                index: 0
            })
        );
        let short = ClusteringProblem {
            importance: vec![],
            ..problem.clone()
        };
        assert_eq!(
            short.validate(),
            Err(ProblemError::LengthMismatch {
                what: "importance",
                expected: 1,
                got: 0
            })
        );
        let demo = ClusteringProblem {
            utility: UtilityModel::GrapeLog,
            ..problem
        };
        assert_eq!(demo.validate(), Ok(()));
    }
}
