//! `corral merge DIR… --out DIR`: the shards of one sweep joined into what one unsharded run
//! writes — the same trials.csv, curves.csv, experiment.json and figure — after checking that
//! they are the shards of one experiment (its digest, corral's version), each once, none
//! missing and each complete. `merge.json` beside them says which directory gave which shard.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::Serialize;

use super::results::TrialResult;
use super::{ExperimentReport, Shard, read_report, write_outputs};
use crate::trials;

/// `corral merge`'s arguments.
#[derive(Args, Clone, Debug)]
pub struct MergeArgs {
    /// The shards' output directories (each a `corral experiment … --shard K/N --out DIR`).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Where the merged sweep goes.
    #[arg(long)]
    pub out: PathBuf,
    /// Print nothing on success.
    #[arg(long)]
    pub quiet: bool,
}

/// One shard as `merge.json` lists it.
#[derive(Serialize)]
struct ShardRecord {
    dir: String,
    shard: String,
    transport: String,
    corral_version: String,
    trials: usize,
}

/// What a merge gives: the files written and the merged report.
pub struct Merged {
    /// The files written.
    pub written: Vec<PathBuf>,
    /// The merged `experiment.json`.
    pub report: ExperimentReport,
}

/// A shard's directory read: its report and its trials.
struct ShardRun {
    dir: PathBuf,
    report: ExperimentReport,
    shard: Shard,
    results: Vec<TrialResult>,
}

/// Reads the shard in `dir`: its report, and every trial it owes (an absent one is an
/// incomplete shard).
fn read_shard(dir: &Path) -> Result<ShardRun> {
    let report = read_report(dir).with_context(|| {
        format!(
            "{} is not the output of a sweep (no readable experiment.json)",
            dir.display()
        )
    })?;
    let Some(shard) = report.shard else {
        bail!(
            "{} is a whole sweep, not a shard (run with --shard K/N)",
            dir.display()
        );
    };
    let variants = report.variant_labels().len();
    let owed: Vec<u32> = (0..report.trials).filter(|&t| shard.holds(t)).collect();
    let mut results = Vec::with_capacity(variants * owed.len());
    let mut absent = 0;
    for v in 0..variants {
        for &trial in &owed {
            let path = dir.join("results").join(format!("{v}-{trial}.json"));
            match trials::kept::<TrialResult>(&path) {
                Some(r) if r.variant == v && r.trial == trial => results.push(r),
                _ => absent += 1,
            }
        }
    }
    if absent > 0 {
        bail!(
            "{}: shard {shard} is incomplete ({absent} of {} trials absent): run its command \
             again to run the rest",
            dir.display(),
            variants * owed.len()
        );
    }
    Ok(ShardRun {
        dir: dir.to_path_buf(),
        report,
        shard,
        results,
    })
}

/// Checks that `shards` are every shard of one experiment, each once.
fn check_shards(shards: &[ShardRun]) -> Result<()> {
    let first = &shards[0];
    for s in shards {
        if s.report.spec_digest != s.report.identity().digest() {
            bail!(
                "{}: experiment.json does not match its own digest (edited by hand?)",
                s.dir.display()
            );
        }
        if s.report.spec_digest != first.report.spec_digest {
            bail!(
                "{} is a shard of another experiment than {} (another spec, seeds or trials)",
                s.dir.display(),
                first.dir.display()
            );
        }
        if s.report.corral_version != first.report.corral_version {
            bail!(
                "{} ran with corral {}, {} with corral {}: run every shard with one version",
                s.dir.display(),
                s.report.corral_version,
                first.dir.display(),
                first.report.corral_version
            );
        }
        if s.shard.of != first.shard.of {
            bail!(
                "{} is shard {} and {} is shard {}: the shards of one merge split the trials \
                 the same way",
                s.dir.display(),
                s.shard,
                first.dir.display(),
                first.shard
            );
        }
    }
    let of = first.shard.of;
    for index in 1..=of {
        let given: Vec<&ShardRun> = shards.iter().filter(|s| s.shard.index == index).collect();
        match given.as_slice() {
            [] => bail!("shard {index}/{of} is missing"),
            [_] => {}
            [a, b, ..] => bail!(
                "shard {index}/{of} is given twice: {} and {}",
                a.dir.display(),
                b.dir.display()
            ),
        }
    }
    Ok(())
}

/// Merges the shards of `args` into `args.out`.
pub fn merge(args: &MergeArgs) -> Result<Merged> {
    let mut shards: Vec<ShardRun> = args
        .shards
        .iter()
        .map(|d| read_shard(d))
        .collect::<Result<_>>()?;
    check_shards(&shards)?;
    shards.sort_by_key(|s| s.shard.index);
    let mut results: Vec<TrialResult> = shards.iter().flat_map(|s| s.results.clone()).collect();
    results.sort_by_key(|r| (r.variant, r.trial));
    let mut transports: Vec<&str> = Vec::new();
    for s in &shards {
        if !transports.contains(&s.report.transport.as_str()) {
            transports.push(&s.report.transport);
        }
    }
    let mut report = ExperimentReport {
        shard: None,
        transport: transports.join(", "),
        ..shards[0].report.clone()
    };
    report.summarize(&results);
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut written = write_outputs(out, &report, &results)?;
    let records: Vec<ShardRecord> = shards
        .iter()
        .map(|s| ShardRecord {
            dir: s.dir.display().to_string(),
            shard: s.shard.to_string(),
            transport: s.report.transport.clone(),
            corral_version: s.report.corral_version.clone(),
            trials: s.results.len(),
        })
        .collect();
    let path = out.join("merge.json");
    std::fs::write(&path, serde_json::to_string_pretty(&records)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    written.push(path);
    Ok(Merged { written, report })
}
