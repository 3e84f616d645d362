//! The partition Π of the leaders into clusters, one per target (Algorithm 1, line 2).
//!
//! Stored as one `u16` per leader slot so that it travels on the wire as a plain `[u16]` slice,
//! with the cluster sizes |V_k| kept up to date beside it, so that a GRAPE decision costs
//! O(number of targets) instead of a pass over all leaders. Clones share the storage until one
//! of them changes, so passing a partition around in one process costs no copy.

use std::sync::Arc;

/// Why a received or configured partition was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PartitionError {
    /// An entry names a target that does not exist.
    #[error("leader slot {slot}: target {entry} is out of range (there are {n_targets} targets)")]
    EntryOutOfRange {
        /// The leader slot holding the entry.
        slot: usize,
        /// The entry found.
        entry: u16,
        /// The number of targets of the problem.
        n_targets: usize,
    },
}

/// A partition Π = {V_1, …, V_p} of the leaders: for every leader slot, the target whose cluster
/// it belongs to, or [`Partition::VOID`] when it is in none.
///
/// Leader slots are the indices `0..n_leaders` the caller gives its leaders; targets are indexed
/// `0..n_targets`. Cloning is O(1): clones share one buffer until one of them changes (copy on
/// write), so adopting a neighbour's partition in the same process costs no copy. Equality
/// compares the entries.
#[derive(Clone, Debug)]
pub struct Partition(Arc<Clusters>);

/// The shared contents of a [`Partition`].
#[derive(Clone, Debug)]
struct Clusters {
    entries: Vec<u16>,
    /// `sizes[k]` = |V_k| for every `k < sizes.len()`; larger indices have no member.
    sizes: Vec<usize>,
}

impl Clusters {
    fn counted(entries: &[u16]) -> Clusters {
        let mut clusters = Clusters {
            entries: Vec::new(),
            sizes: Vec::new(),
        };
        clusters.assign(entries);
        clusters
    }

    fn assign(&mut self, entries: &[u16]) {
        self.entries.clear();
        self.entries.extend_from_slice(entries);
        self.sizes.clear();
        for &e in entries {
            if e != Partition::VOID {
                self.count(e);
            }
        }
    }

    fn count(&mut self, entry: u16) {
        let k = usize::from(entry);
        if k >= self.sizes.len() {
            self.sizes.resize(k + 1, 0);
        }
        self.sizes[k] += 1;
    }
}

impl Partition {
    /// The entry of a leader that belongs to no cluster (not assigned yet, gone, or in the void
    /// task of the original GRAPE demo).
    pub const VOID: u16 = u16::MAX;

    /// The partition of Algorithm 1, line 2: `n_leaders` slots, every cluster empty.
    pub fn new(n_leaders: usize) -> Partition {
        Partition(Arc::new(Clusters {
            entries: vec![Partition::VOID; n_leaders],
            sizes: Vec::new(),
        }))
    }

    /// A partition from its wire form, one entry per leader slot; every entry must be below
    /// `n_targets` or be [`Partition::VOID`].
    pub fn from_slice(entries: &[u16], n_targets: usize) -> Result<Partition, PartitionError> {
        if let Some((slot, &entry)) = entries
            .iter()
            .enumerate()
            .find(|&(_, &e)| e != Partition::VOID && usize::from(e) >= n_targets)
        {
            return Err(PartitionError::EntryOutOfRange {
                slot,
                entry,
                n_targets,
            });
        }
        Ok(Partition(Arc::new(Clusters::counted(entries))))
    }

    /// The wire form: one entry per leader slot.
    pub fn as_slice(&self) -> &[u16] {
        &self.0.entries
    }

    /// The number of leader slots.
    pub fn len(&self) -> usize {
        self.0.entries.len()
    }

    /// Whether there are no leader slots at all.
    pub fn is_empty(&self) -> bool {
        self.0.entries.is_empty()
    }

    /// Π(i): the cluster of leader `slot`, or `None` if it is in none (or the slot does not exist).
    pub fn cluster_of(&self, slot: usize) -> Option<usize> {
        self.0
            .entries
            .get(slot)
            .filter(|&&e| e != Partition::VOID)
            .map(|&e| usize::from(e))
    }

    /// V_k: the slots of the leaders in the cluster of target `k`, in ascending slot order.
    pub fn members(&self, k: usize) -> impl Iterator<Item = usize> + '_ {
        self.0
            .entries
            .iter()
            .enumerate()
            .filter(move |&(_, &e)| e != Partition::VOID && usize::from(e) == k)
            .map(|(slot, _)| slot)
    }

    /// |V_k|: the number of leaders in the cluster of target `k`, in O(1).
    pub fn size(&self, k: usize) -> usize {
        self.0.sizes.get(k).copied().unwrap_or(0)
    }

    /// (|V_1|, …, |V_p|) for the `n_targets` targets.
    pub fn sizes(&self, n_targets: usize) -> Vec<usize> {
        (0..n_targets).map(|k| self.size(k)).collect()
    }

    /// Moves leader `slot` into the cluster of target `cluster`, or out of every cluster for
    /// `None` (Algorithm 1, line 7). Copies the entries first if they are shared with a clone.
    ///
    /// # Panics
    /// If `slot` is not a slot of this partition or `cluster` does not fit below
    /// [`Partition::VOID`]: both are the caller's indices, never a peer's.
    pub fn move_to(&mut self, slot: usize, cluster: Option<usize>) {
        let entry = match cluster {
            Some(k) => match u16::try_from(k) {
                Ok(e) if e != Partition::VOID => e,
                _ => panic!("target index {k} does not fit in a partition entry"),
            },
            None => Partition::VOID,
        };
        if self.0.entries[slot] == entry {
            return;
        }
        let clusters = Arc::make_mut(&mut self.0);
        let old = std::mem::replace(&mut clusters.entries[slot], entry);
        if old != Partition::VOID {
            clusters.sizes[usize::from(old)] -= 1;
        }
        if entry != Partition::VOID {
            clusters.count(entry);
        }
    }

    /// Adds empty slots up to `n_leaders` slots (a leader joins, Remark 4). Never removes slots:
    /// a leader that is gone keeps its slot, moved out of every cluster.
    pub fn grow(&mut self, n_leaders: usize) {
        if n_leaders > self.len() {
            Arc::make_mut(&mut self.0)
                .entries
                .resize(n_leaders, Partition::VOID);
        }
    }

    /// Replaces the entries with `entries` (same length or not) and recounts the sizes, reusing
    /// the buffer if no clone shares it. Entries are not range-checked: sizes are kept for
    /// whatever values occur.
    pub(super) fn assign(&mut self, entries: &[u16]) {
        match Arc::get_mut(&mut self.0) {
            Some(clusters) => clusters.assign(entries),
            None => self.0 = Arc::new(Clusters::counted(entries)),
        }
    }
}

impl PartialEq for Partition {
    fn eq(&self, other: &Partition) -> bool {
        Arc::ptr_eq(&self.0, &other.0) || self.0.entries == other.0.entries
    }
}

impl Eq for Partition {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_slice_rejects_entries_naming_missing_targets() {
        assert_eq!(
            Partition::from_slice(&[0, 2, Partition::VOID], 2),
            Err(PartitionError::EntryOutOfRange {
                slot: 1,
                entry: 2,
                n_targets: 2
            })
        );
        assert_eq!(
            Partition::from_slice(&[0], 0),
            Err(PartitionError::EntryOutOfRange {
                slot: 0,
                entry: 0,
                n_targets: 0
            })
        );
        let ok = Partition::from_slice(&[1, Partition::VOID, 1, 0], 2).expect("entries in range");
        assert_eq!(ok.as_slice(), &[1, Partition::VOID, 1, 0]);
        assert_eq!(ok.sizes(3), vec![1, 2, 0]);
    }

    #[test]
    fn moves_keep_sizes_and_members_in_step() {
        let mut p = Partition::new(4);
        assert_eq!(p.sizes(2), vec![0, 0]);
        p.move_to(2, Some(1));
        p.move_to(0, Some(1));
        p.move_to(3, Some(0));
        assert_eq!(p.members(1).collect::<Vec<_>>(), vec![0, 2]);
        assert_eq!(p.sizes(2), vec![1, 2]);
        p.move_to(2, Some(0));
        p.move_to(0, None);
        assert_eq!(p.cluster_of(0), None);
        assert_eq!(p.cluster_of(2), Some(0));
        assert_eq!(p.cluster_of(9), None);
        assert_eq!(p.sizes(2), vec![2, 0]);
        assert_eq!(p.members(0).collect::<Vec<_>>(), vec![2, 3]);
        let recounted = Partition::from_slice(p.as_slice(), 2).expect("entries in range");
        assert_eq!(recounted.sizes(2), p.sizes(2));
        p.grow(6);
        assert_eq!(p.len(), 6);
        assert_eq!(p.cluster_of(5), None);
    }

    #[test]
    fn a_clone_is_unaffected_by_changes_to_the_original() {
        let mut p = Partition::from_slice(&[0, 1, 1], 2).expect("entries in range");
        let q = p.clone();
        p.move_to(1, Some(0));
        p.assign(&[Partition::VOID, 0, 0]);
        assert_eq!(q.as_slice(), &[0, 1, 1]);
        assert_eq!(q.sizes(2), vec![1, 2]);
        assert_eq!(p.sizes(2), vec![2, 0]);
        assert_ne!(p, q);
        let mut r = q.clone();
        r.assign(&[0, 1, 1]);
        assert_eq!(r, q);
    }
}
