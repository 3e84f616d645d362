//! A small map from robot id to a value, kept as a vector sorted by id.
//!
//! What a robot keeps per peer (the states it heard, the links it hears them on) is a few dozen
//! entries, looked up and walked every tick and changed rarely: a sorted vector walks them in
//! ascending id, so every sum over them runs in peer-id order, in one contiguous pass.

use crate::message::RobotId;

/// Values by robot id, in ascending id.
#[derive(Clone, Debug)]
pub struct ById<T> {
    entries: Vec<(RobotId, T)>,
}

impl<T> Default for ById<T> {
    fn default() -> Self {
        ById {
            entries: Vec::new(),
        }
    }
}

impl<T> ById<T> {
    /// An empty map.
    pub fn new() -> Self {
        Self::default()
    }

    /// Where `id` is, or where it would go.
    fn find(&self, id: RobotId) -> Result<usize, usize> {
        self.entries.binary_search_by_key(&id, |e| e.0)
    }

    /// The value of `id`.
    pub fn get(&self, id: RobotId) -> Option<&T> {
        let at = self.find(id).ok()?;
        Some(&self.entries[at].1)
    }

    /// Whether `id` has a value.
    pub fn contains(&self, id: RobotId) -> bool {
        self.find(id).is_ok()
    }

    /// Keeps `value` as `id`'s unless `keep_old` says the value held before stays.
    pub fn offer(&mut self, id: RobotId, value: T, keep_old: impl FnOnce(&T) -> bool) {
        let found = self.find(id);
        self.settle(found, id, value, keep_old);
    }

    /// [`ById::offer`] at `found`, where `id` is or would go.
    fn settle(
        &mut self,
        found: Result<usize, usize>,
        id: RobotId,
        value: T,
        keep_old: impl FnOnce(&T) -> bool,
    ) {
        match found {
            Ok(at) if keep_old(&self.entries[at].1) => {}
            Ok(at) => self.entries[at].1 = value,
            Err(at) => self.entries.insert(at, (id, value)),
        }
    }

    /// Offers values in ascending id: see [`Ascending`].
    pub fn ascending(&mut self) -> Ascending<'_, T> {
        Ascending { map: self, at: 0 }
    }

    /// Gives `id` the value `make` returns if it has none yet; `make` is not called otherwise.
    pub fn try_insert_with<E>(
        &mut self,
        id: RobotId,
        make: impl FnOnce() -> Result<T, E>,
    ) -> Result<(), E> {
        if let Err(at) = self.find(id) {
            self.entries.insert(at, (id, make()?));
        }
        Ok(())
    }

    /// Removes `id`'s value, if any.
    pub fn remove(&mut self, id: RobotId) {
        if let Ok(at) = self.find(id) {
            self.entries.remove(at);
        }
    }

    /// Forgets every value `keep` rejects.
    pub fn retain(&mut self, mut keep: impl FnMut(&T) -> bool) {
        self.entries.retain(|(_, v)| keep(v));
    }

    /// Every value, in ascending id.
    pub fn values(&self) -> impl Iterator<Item = &T> {
        self.entries.iter().map(|(_, v)| v)
    }

    /// Every id and its value, in ascending id.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (RobotId, &mut T)> {
        self.entries.iter_mut().map(|(id, v)| (*id, v))
    }
}

/// Offers to a [`ById`] in ascending id: each id's place is found by walking on from the last
/// one's instead of by a binary search, so a batch sorted by id costs one sequential pass over
/// the map (a robot's heard states, for the packets of a tick, which come sorted by sender).
pub struct Ascending<'a, T> {
    map: &'a mut ById<T>,
    /// Where the last id offered is or went.
    at: usize,
}

impl<T> Ascending<'_, T> {
    /// [`ById::offer`]. An id below the last one offered is still placed right, by a walk from
    /// the start.
    pub fn offer(&mut self, id: RobotId, value: T, keep_old: impl FnOnce(&T) -> bool) {
        let entries = &self.map.entries;
        if self.at > 0 && entries.get(self.at - 1).is_none_or(|e| e.0 > id) {
            self.at = 0;
        }
        while entries.get(self.at).is_some_and(|e| e.0 < id) {
            self.at += 1;
        }
        let found = match entries.get(self.at) {
            Some(e) if e.0 == id => Ok(self.at),
            _ => Err(self.at),
        };
        self.map.settle(found, id, value, keep_old);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_stay_in_id_order_and_a_value_is_made_only_for_a_new_id() {
        let mut map: ById<&str> = ById::new();
        for (id, name) in [(5, "e"), (1, "a"), (3, "c")] {
            map.try_insert_with(id, || Ok::<_, ()>(name)).unwrap();
        }
        map.try_insert_with(3, || Err("not called"))
            .expect("an id present is left alone");
        assert_eq!(map.try_insert_with(4, || Err("failed")), Err("failed"));
        assert!(!map.contains(4));
        let ids: Vec<RobotId> = map.iter_mut().map(|(id, _)| id).collect();
        assert_eq!(ids, [1, 3, 5]);
        map.remove(3);
        map.remove(9);
        assert_eq!(map.values().copied().collect::<Vec<_>>(), ["a", "e"]);
        assert_eq!(map.get(5), Some(&"e"));
    }

    #[test]
    fn ascending_offers_end_as_single_offers_do_also_out_of_order() {
        // (id, value) batches: ids ascending with repeats, new ids among known ones, then a
        // batch that goes back below its last id.
        let batches: [&[(RobotId, u32)]; 3] = [
            &[(2, 1), (4, 1), (4, 2), (9, 1)],
            &[(1, 3), (4, 0), (5, 3), (9, 3), (12, 3)],
            &[(5, 4), (3, 4), (3, 2), (12, 9), (0, 4)],
        ];
        // The value held stays if it is larger than the one offered.
        let keep_old = |offered: u32| move |old: &u32| *old > offered;
        let (mut single, mut walked) = (ById::new(), ById::new());
        for batch in batches {
            let mut ascending = walked.ascending();
            for &(id, v) in batch {
                single.offer(id, v, keep_old(v));
                ascending.offer(id, v, keep_old(v));
            }
        }
        let all = |m: &mut ById<u32>| m.iter_mut().map(|(id, v)| (id, *v)).collect::<Vec<_>>();
        let expected = [
            (0, 4),
            (1, 3),
            (2, 1),
            (3, 4),
            (4, 2),
            (5, 4),
            (9, 3),
            (12, 9),
        ];
        assert_eq!(all(&mut single), expected);
        assert_eq!(all(&mut walked), expected);
    }
}
