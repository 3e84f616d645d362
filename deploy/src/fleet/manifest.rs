//! What a world over Zenoh tells a host that joins its run, so that both ends are sure to run
//! the same scenario with the same seed: a digest of the resolved plan (every robot's
//! configuration), and which robots are to join from elsewhere.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::scenario::RunPlan;

/// The world's answer to a joining host.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    /// The scenario's name (for messages only: the digest decides).
    pub scenario: String,
    /// The seed.
    pub seed: u64,
    /// SHA-256 of every robot's resolved configuration, hex.
    pub digest: String,
    /// The robots the world does not start itself.
    pub remote: BTreeSet<u32>,
}

impl Manifest {
    /// The manifest of `plan` with robots `remote` joining from elsewhere.
    pub fn of(plan: &RunPlan, remote: &BTreeSet<u32>) -> anyhow::Result<Manifest> {
        Ok(Manifest {
            scenario: plan.name.clone(),
            seed: plan.seed,
            digest: digest(plan)?,
            remote: remote.clone(),
        })
    }

    /// Refuses a plan that is not this manifest's, naming what differs.
    pub fn check(&self, plan: &RunPlan) -> anyhow::Result<()> {
        let here = digest(plan)?;
        if here != self.digest {
            anyhow::bail!(
                "this host's scenario or seed differ from the world's: the world runs {} with seed {} (digest {}), this host {} with seed {} (digest {}); give both ends the same scenario file and --seed",
                self.scenario,
                self.seed,
                &self.digest[..12],
                plan.name,
                plan.seed,
                &here[..12]
            );
        }
        Ok(())
    }
}

/// SHA-256 of `plan`'s robot configurations as JSON (what each robot process is given).
fn digest(plan: &RunPlan) -> anyhow::Result<String> {
    let bytes = serde_json::to_vec(&plan.agents)?;
    Ok(Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::plan_run;

    #[test]
    fn the_same_scenario_and_seed_pass_and_another_seed_is_refused() {
        let plan = plan_run("formation", Some(1)).unwrap();
        let manifest = Manifest::of(&plan, &[1, 2].into()).unwrap();
        assert!(
            manifest
                .check(&plan_run("formation", Some(1)).unwrap())
                .is_ok()
        );
        let other = plan_run("formation", Some(2)).unwrap();
        let why = manifest.check(&other).unwrap_err().to_string();
        assert!(why.contains("seed 1") && why.contains("seed 2"), "{why}");
        let text = serde_json::to_string(&manifest).unwrap();
        assert_eq!(serde_json::from_str::<Manifest>(&text).unwrap(), manifest);
    }
}
