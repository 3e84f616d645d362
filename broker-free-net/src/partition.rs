//! Network partitions, `[[net.partitions]]`: from time `t` until `until` the robots are split
//! into groups, and no packet travels between two robots of different groups — on any link:
//! the leaders' graph, a target's and a follower's links alike. A robot in no group is cut off
//! from everyone while the split holds; a split without `until` never heals.
//!
//! The split is a time-dependent mask on the links, judged like the graph on the receiving side
//! at the packet's send tick, so both transports drop the same packets. Times become ticks as a
//! graph switch's do (the first tick at or after the time), and the split holds over the ticks
//! [tick(t), tick(until)). Robot ids are the run's: targets, then leaders, then followers.

use serde::{Deserialize, Serialize};

use crate::graph::{GraphError, effect_tick, invalid};

/// One `[[net.partitions]]` entry, e.g.
/// `{ t = 10.0, until = 20.0, groups = [[1, 2, 3], [4, 5, 6]] }`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Partition {
    /// Simulated time (s) the split starts; finite and >= 0.
    pub t: f64,
    /// Simulated time (s) it heals, at least one tick after `t`; left out, it never heals.
    #[serde(default)]
    pub until: Option<f64>,
    /// The groups: non-empty, disjoint lists of robot ids. Robots in no group hear nobody.
    pub groups: Vec<Vec<u32>>,
}

/// One validated split, in ticks.
#[derive(Clone, Debug, PartialEq)]
struct Split {
    /// First tick of the split.
    from: u64,
    /// First tick after it; `None`: never heals.
    until: Option<u64>,
    /// Per robot id, the index of its group; `None`: in no group.
    group_of: Vec<Option<usize>>,
    /// The groups as written, for the observer's events.
    groups: Vec<Vec<u32>>,
}

/// The validated partitions of a run: which links are cut at each tick.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Partitions {
    /// The splits in increasing, non-overlapping time.
    splits: Vec<Split>,
}

impl Partitions {
    /// Validates `entries` for a run of `robots` robots (ids `0..robots`) with ticks of `dt_s`
    /// seconds. Refused, with the field named under `net.partitions[i]`: a `t` not finite or
    /// below 0, an `until` not at least one tick after `t`, an empty list of groups or an empty
    /// group, a robot id not in the run or in two groups, an entry that starts before the one
    /// listed before it has healed (or after one that never heals).
    pub fn compile(entries: &[Partition], robots: usize, dt_s: f64) -> Result<Self, GraphError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(invalid("dt_s".into(), "finite and > 0 (s)".into(), dt_s));
        }
        let mut splits: Vec<Split> = Vec::with_capacity(entries.len());
        for (i, entry) in entries.iter().enumerate() {
            let path = format!("net.partitions[{i}]");
            if !(entry.t.is_finite() && entry.t >= 0.0) {
                let expected = "finite and >= 0 (s)".into();
                return Err(invalid(format!("{path}.t"), expected, entry.t));
            }
            let from = effect_tick(entry.t, dt_s);
            if let Some(previous) = splits.last() {
                let before = format!("net.partitions[{}]", i - 1);
                let expected = match previous.until {
                    None => Some(format!("nothing after {before}, which never heals")),
                    Some(healed) if from < healed => Some(format!(
                        "at or after {before}.until = {} (partitions must not overlap)",
                        entries[i - 1].until.unwrap_or(f64::NAN)
                    )),
                    Some(_) => None,
                };
                if let Some(expected) = expected {
                    return Err(invalid(format!("{path}.t"), expected, entry.t));
                }
            }
            let until = match entry.until {
                None => None,
                Some(u) if u.is_finite() && effect_tick(u, dt_s) > from => {
                    Some(effect_tick(u, dt_s))
                }
                Some(u) => {
                    let expected = format!(
                        "at least one tick (dt = {dt_s} s) after t = {} and finite",
                        entry.t
                    );
                    return Err(invalid(format!("{path}.until"), expected, u));
                }
            };
            let group_of = group_of(&entry.groups, robots, &path)?;
            splits.push(Split {
                from,
                until,
                group_of,
                groups: entry.groups.clone(),
            });
        }
        Ok(Partitions { splits })
    }

    /// The index (in `[[net.partitions]]`) of the split in force at `tick`, if one is.
    pub fn active_at(&self, tick: u64) -> Option<usize> {
        let i = self
            .splits
            .partition_point(|s| s.from <= tick)
            .checked_sub(1)?;
        let split = &self.splits[i];
        split.until.is_none_or(|u| tick < u).then_some(i)
    }

    /// The groups of the split with index `i`, as written.
    pub fn groups(&self, i: usize) -> &[Vec<u32>] {
        self.splits.get(i).map_or(&[], |s| &s.groups)
    }

    /// Whether the split in force at `tick` (a packet's send tick) cuts the link from `sender`
    /// to `receiver`: they are not in one group, or one of them is in none.
    pub fn cuts(&self, sender: u32, receiver: u32, tick: u64) -> bool {
        let Some(i) = self.active_at(tick) else {
            return false;
        };
        let group = |id: u32| self.splits[i].group_of.get(id as usize).copied().flatten();
        match (group(sender), group(receiver)) {
            (Some(a), Some(b)) => a != b,
            _ => true,
        }
    }
}

/// Each robot's group under `groups` (`None`: in none), checking that the groups are non-empty
/// and disjoint and hold robots of the run; errors are named under `path`.
fn group_of(
    groups: &[Vec<u32>],
    robots: usize,
    path: &str,
) -> Result<Vec<Option<usize>>, GraphError> {
    if groups.is_empty() {
        let expected = "at least one group of robot ids".into();
        return Err(invalid(format!("{path}.groups"), expected, "[]"));
    }
    let mut group_of = vec![None; robots];
    for (g, members) in groups.iter().enumerate() {
        if members.is_empty() {
            let expected = "a non-empty list of robot ids".into();
            return Err(invalid(format!("{path}.groups[{g}]"), expected, "[]"));
        }
        for (m, &id) in members.iter().enumerate() {
            let field = format!("{path}.groups[{g}][{m}]");
            let Some(slot) = group_of.get_mut(id as usize) else {
                let expected =
                    format!("a robot id < {robots} (targets, then leaders, then followers)");
                return Err(invalid(field, expected, id));
            };
            if let Some(other) = slot.replace(g) {
                let expected = format!("a robot in one group only (it is in groups[{other}])");
                return Err(invalid(field, expected, id));
            }
        }
    }
    Ok(group_of)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(t: f64, until: Option<f64>, groups: &[&[u32]]) -> Partition {
        Partition {
            t,
            until,
            groups: groups.iter().map(|g| g.to_vec()).collect(),
        }
    }

    fn field(entries: &[Partition]) -> String {
        match Partitions::compile(entries, 7, 0.1) {
            Err(GraphError::Invalid { field, .. }) => field,
            Ok(_) => "accepted".into(),
        }
    }

    #[test]
    fn a_split_cuts_exactly_the_cross_group_links_within_its_window() {
        // Seven robots, 0..=5 in two groups, robot 6 in none; the split holds over ticks
        // [10, 20) at dt = 0.1 s (1.0 s and 2.0 s).
        let groups: &[&[u32]] = &[&[0, 1, 2], &[3, 4, 5]];
        let p = Partitions::compile(&[entry(1.0, Some(2.0), groups)], 7, 0.1).unwrap();
        let group = |id: u32| groups.iter().position(|g| g.contains(&id));
        for tick in 0..30 {
            let holds = (10..20).contains(&tick);
            assert_eq!(p.active_at(tick), holds.then_some(0), "tick {tick}");
            for a in 0..7 {
                for b in 0..7 {
                    let cut = holds && (group(a).is_none() || group(a) != group(b));
                    assert_eq!(p.cuts(a, b, tick), cut, "{a} -> {b} at tick {tick}");
                }
            }
        }
        // The robot in no group hears nobody and nobody hears it, within the window only.
        assert!((0..7).all(|b| p.cuts(6, b, 15) && p.cuts(b, 6, 15)));
        assert!((0..7).all(|b| !p.cuts(6, b, 20) && !p.cuts(b, 6, 9)));
    }

    #[test]
    fn a_split_without_until_never_heals_and_splits_follow_each_other() {
        let halves: &[&[u32]] = &[&[0, 1, 2], &[3, 4, 5, 6]];
        let entries = [entry(0.0, Some(0.5), halves), entry(0.5, None, &[&[0, 3]])];
        let p = Partitions::compile(&entries, 7, 0.1).unwrap();
        assert_eq!(p.active_at(0), Some(0));
        assert_eq!(p.active_at(4), Some(0));
        assert_eq!(p.active_at(5), Some(1));
        assert_eq!(p.active_at(u64::MAX), Some(1));
        assert!(p.cuts(0, 3, 4) && !p.cuts(0, 3, 5) && p.cuts(0, 1, 5));
        assert_eq!(p.groups(1), &[vec![0, 3]]);
        assert!(!Partitions::default().cuts(0, 1, 0));
    }

    #[test]
    fn each_refusal_names_its_field() {
        let two: &[&[u32]] = &[&[0, 1], &[2, 3]];
        assert_eq!(field(&[entry(-1.0, None, two)]), "net.partitions[0].t");
        assert_eq!(field(&[entry(f64::NAN, None, two)]), "net.partitions[0].t");
        assert_eq!(
            field(&[entry(1.0, Some(1.0), two)]),
            "net.partitions[0].until"
        );
        assert_eq!(
            field(&[entry(1.0, Some(0.5), two)]),
            "net.partitions[0].until"
        );
        assert_eq!(
            field(&[entry(1.0, Some(f64::INFINITY), two)]),
            "net.partitions[0].until"
        );
        assert_eq!(field(&[entry(1.0, None, &[])]), "net.partitions[0].groups");
        assert_eq!(
            field(&[entry(1.0, None, &[&[0], &[]])]),
            "net.partitions[0].groups[1]"
        );
        assert_eq!(
            field(&[entry(1.0, None, &[&[0, 7]])]),
            "net.partitions[0].groups[0][1]"
        );
        assert_eq!(
            field(&[entry(1.0, None, &[&[0, 1], &[2, 1]])]),
            "net.partitions[0].groups[1][1]"
        );
        let overlapping = [entry(1.0, Some(3.0), two), entry(2.0, None, two)];
        assert_eq!(field(&overlapping), "net.partitions[1].t");
        let after_a_permanent_one = [entry(1.0, None, two), entry(5.0, None, two)];
        assert_eq!(field(&after_a_permanent_one), "net.partitions[1].t");
        let unordered = [entry(5.0, Some(6.0), two), entry(1.0, Some(2.0), two)];
        assert_eq!(field(&unordered), "net.partitions[1].t");
        let back_to_back = [entry(1.0, Some(3.0), two), entry(3.0, None, two)];
        assert_eq!(field(&back_to_back), "accepted");
    }
}
