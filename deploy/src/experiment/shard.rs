//! Shards of a sweep: `--shard K/N` runs the trials whose number i (0-based) has
//! i mod N = K − 1, every variant of trial i together, so paired trials stay in one shard and
//! N machines of a batch scheduler share one experiment; `corral merge` puts the shards back
//! together into what one unsharded run writes.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// One of N shards of a sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which one, from 1.
    pub index: u32,
    /// How many there are.
    pub of: u32,
}

impl Shard {
    /// Whether trial number `trial` (0-based) belongs to this shard.
    pub fn holds(self, trial: u32) -> bool {
        trial % self.of == self.index - 1
    }

    /// How many of `trials` trials belong to this shard.
    pub fn trials_of(self, trials: u32) -> u32 {
        (0..trials).filter(|&t| self.holds(t)).count() as u32
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.of)
    }
}

impl FromStr for Shard {
    type Err = String;

    /// `K/N` with 1 ≤ K ≤ N.
    fn from_str(s: &str) -> Result<Self, String> {
        let expected = || format!("expected K/N with 1 <= K <= N (e.g. 2/8), got {s:?}");
        let (k, n) = s.split_once('/').ok_or_else(expected)?;
        let (index, of): (u32, u32) = (
            k.trim().parse().map_err(|_| expected())?,
            n.trim().parse().map_err(|_| expected())?,
        );
        if index == 0 || index > of {
            return Err(expected());
        }
        Ok(Shard { index, of })
    }
}

/// What makes two runs of a sweep the same experiment, with the same trials: everything of
/// the resolved experiment but how and where it ran.
#[derive(Serialize)]
pub struct SpecIdentity<'a> {
    /// The experiment's name.
    pub name: &'a str,
    /// Its description.
    pub description: &'a str,
    /// Its base scenario as written.
    pub base: &'a str,
    /// The figure's metric.
    pub metric: &'a str,
    /// Each axis's name and labels.
    pub axes: &'a [(String, Vec<String>)],
    /// Trials per variant.
    pub trials: u32,
    /// Every trial's seed.
    pub seeds: &'a [u64],
    /// Every variant's scenario as run.
    pub scenarios: &'a [String],
}

impl SpecIdentity<'_> {
    /// The SHA-256 of its JSON form, in hex.
    pub fn digest(&self) -> String {
        let json = serde_json::to_vec(self).expect("plain data serializes");
        Sha256::digest(json)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shard_is_k_over_n_with_k_from_one_to_n() {
        assert_eq!("2/3".parse(), Ok(Shard { index: 2, of: 3 }));
        assert_eq!(Shard { index: 2, of: 3 }.to_string(), "2/3");
        for bad in ["0/3", "4/3", "1/0", "1", "a/b", "-1/2", "1/2/3", ""] {
            let err = bad.parse::<Shard>().unwrap_err();
            assert!(err.contains("K/N"), "{bad}: {err}");
        }
    }

    #[test]
    fn the_shards_of_n_hold_every_trial_once() {
        for of in 1..=4 {
            for trial in 0..11 {
                let holders = (1..=of)
                    .filter(|&index| Shard { index, of }.holds(trial))
                    .count();
                assert_eq!(holders, 1, "trial {trial} of {of} shards");
            }
            let total: u32 = (1..=of)
                .map(|index| Shard { index, of }.trials_of(11))
                .sum();
            assert_eq!(total, 11);
        }
    }

    #[test]
    fn the_digest_changes_with_any_part_of_the_spec() {
        let axes = vec![("delay (s)".to_string(), vec!["0".to_string()])];
        let scenarios = vec!["[run]\n".to_string()];
        let identity = |seeds: &[u64], metric: &str| {
            SpecIdentity {
                name: "delay",
                description: "",
                base: "rescue10",
                metric,
                axes: &axes,
                trials: seeds.len() as u32,
                seeds,
                scenarios: &scenarios,
            }
            .digest()
        };
        let a = identity(&[1, 2], "slot_error");
        assert_eq!(a.len(), 64);
        assert_eq!(a, identity(&[1, 2], "slot_error"));
        assert_ne!(a, identity(&[2, 3], "slot_error"));
        assert_ne!(a, identity(&[1, 2], "formation_error"));
    }
}
