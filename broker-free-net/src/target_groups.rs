//! Which targets act as one (Remark 5): targets that came closer than the merge distance are
//! one combined target at their centroid, for good. The robots apply the rule to the positions
//! they hear; the world applies it to the camera's, to measure the team's error against the
//! target the mission means.

/// Which targets act as one (Remark 5): every target's group, named by its lowest target
/// index (the root). Merges are permanent, so the groups only ever coarsen.
#[derive(Clone, Debug, PartialEq)]
pub struct TargetGroups {
    roots: Vec<usize>,
}

impl TargetGroups {
    /// `n_targets` targets, each its own group.
    pub fn new(n_targets: usize) -> TargetGroups {
        TargetGroups {
            roots: (0..n_targets).collect(),
        }
    }

    /// The root of target `k`'s group (`k` itself if out of range).
    pub fn root(&self, k: usize) -> usize {
        self.roots.get(k).copied().unwrap_or(k)
    }

    /// How many merges have happened: the number of targets minus the number of groups.
    pub fn merges(&self) -> usize {
        let groups = (0..self.roots.len())
            .filter(|&k| self.roots[k] == k)
            .count();
        self.roots.len() - groups
    }

    /// The targets of the group rooted at `root`, in index order.
    pub fn members(&self, root: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.roots.len()).filter(move |&k| self.roots[k] == root)
    }

    /// Merges every two groups that have targets closer than `distance`, by the positions
    /// known (`None`: not heard). Returns whether any merge happened.
    pub fn observe(&mut self, positions: &[Option<[f64; 2]>], distance: f64) -> bool {
        let before = self.merges();
        let n = self.roots.len().min(positions.len());
        for a in 0..n {
            for b in a + 1..n {
                let (Some(pa), Some(pb)) = (positions[a], positions[b]) else {
                    continue;
                };
                let close = (pa[0] - pb[0]).hypot(pa[1] - pb[1]) < distance;
                if close && self.roots[a] != self.roots[b] {
                    self.join(self.roots[a], self.roots[b]);
                }
            }
        }
        self.merges() > before
    }

    fn join(&mut self, a: usize, b: usize) {
        let (keep, gone) = (a.min(b), a.max(b));
        for r in &mut self.roots {
            if *r == gone {
                *r = keep;
            }
        }
    }

    /// The centroid of the known positions of the targets of the group rooted at `root`, or
    /// `None` if none is known: the combined target that the merged cluster tracks (Remark 5).
    pub fn centroid(&self, root: usize, positions: &[Option<[f64; 2]>]) -> Option<[f64; 2]> {
        let known: Vec<[f64; 2]> = self
            .members(root)
            .filter_map(|k| positions.get(k).copied().flatten())
            .collect();
        (!known.is_empty()).then(|| {
            let n = known.len() as f64;
            let sum = known
                .iter()
                .fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
            [sum[0] / n, sum[1] / n]
        })
    }

    /// GRAPE's view of the targets under these groups (eq. 3): every target of a group sits at
    /// the centroid of the group's `base` positions, the root carries the group's summed
    /// importance and the other members none. A leader therefore never prefers a merged-away
    /// target: at the same distance its utility −w_d d is below the root's w_r R / q − w_d d.
    pub fn clustering_targets(
        &self,
        base_positions: &[[f64; 2]],
        base_importance: &[f64],
    ) -> (Vec<[f64; 2]>, Vec<f64>) {
        let known: Vec<Option<[f64; 2]>> = base_positions.iter().copied().map(Some).collect();
        let mut positions = base_positions.to_vec();
        let mut importance = base_importance.to_vec();
        for (k, (p, r)) in positions.iter_mut().zip(importance.iter_mut()).enumerate() {
            let root = self.root(k);
            if let Some(c) = self.centroid(root, &known) {
                *p = c;
            }
            *r = if root == k {
                self.members(k).filter_map(|m| base_importance.get(m)).sum()
            } else {
                0.0
            };
        }
        (positions, importance)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_closer_than_the_distance_merge_into_the_lowest_index_for_good() {
        let mut g = TargetGroups::new(3);
        let far = [Some([0.0, 0.0]), Some([5.0, 0.0]), Some([10.0, 0.0])];
        assert!(!g.observe(&far, 1.0));
        assert_eq!(g.merges(), 0);
        let near = [Some([0.0, 0.0]), Some([9.5, 0.0]), Some([10.0, 0.0])];
        assert!(g.observe(&near, 1.0));
        assert_eq!((g.root(0), g.root(1), g.root(2)), (0, 1, 1));
        // Moving apart again does not split the group; an unheard target merges nothing.
        assert!(!g.observe(&far, 1.0));
        assert!(!g.observe(&[Some([9.6, 0.0]), None, None], 1.0));
        // A member of a group that comes close brings its whole group along.
        assert!(g.observe(&[Some([0.0, 0.0]), None, Some([0.1, 0.0])], 1.0));
        assert_eq!((g.root(1), g.root(2)), (0, 0));
        assert_eq!(g.merges(), 2);
        assert_eq!(g.members(0).collect::<Vec<_>>(), vec![0, 1, 2]);
    }

    #[test]
    fn a_merged_group_is_one_target_at_the_centroid_with_the_summed_importance() {
        let mut g = TargetGroups::new(3);
        g.observe(&[Some([0.0, 0.0]), None, Some([0.5, 0.0])], 1.0);
        let base = [[0.0, 0.0], [4.0, 4.0], [2.0, 0.0]];
        let (pos, imp) = g.clustering_targets(&base, &[1.0, 2.0, 3.0]);
        assert_eq!(pos, vec![[1.0, 0.0], [4.0, 4.0], [1.0, 0.0]]);
        assert_eq!(imp, vec![4.0, 2.0, 0.0]);
        let heard = [Some([0.0, 2.0]), None, None];
        assert_eq!(g.centroid(0, &heard), Some([0.0, 2.0]));
        assert_eq!(g.centroid(1, &heard), None);
    }
}
