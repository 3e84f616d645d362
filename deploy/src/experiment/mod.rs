//! `corral experiment`: a sweep of one scenario over one or two axes of values, many trials
//! each, every trial a real run (through processes unless asked otherwise), aggregated into
//! `trials.csv`, `curves.csv`, `experiment.json` and a figure in the paper's form.
//!
//! Trials are paired: trial i of every variant runs with the same seed (the seed moves the
//! leaders' starts), so a difference between two values is the values', not the starts'.
//! A sweep may run as shards (`--shard K/N`, [`shard`]) that `corral merge` joins ([`merge`]).

mod edit;
mod figure;
mod merge;
mod results;
mod shard;
mod spec;
mod table;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::{Deserialize, Serialize};

use crate::trials::{self, Ending, TrialJob, TrialOptions};
pub use edit::set as set_field;
pub use merge::{MergeArgs, merge};
pub use results::{CURVE_HEADER, TrialResult, trial_columns};
pub use shard::Shard;
pub use spec::{Experiment, resolve};
pub use table::render as table;

use crate::catalog::{self, BuiltIn};
use crate::input_error::InputError;

/// The experiments that ship with corral: (name, one-line description, TOML).
pub const BUILT_IN: &[BuiltIn] = &[
    (
        "delay",
        "Fig. 8: the formation error over time for delays of 0 to 5 s, three laws",
        include_str!("../../experiments/delay.toml"),
    ),
    (
        "connectivity",
        "Figs. 9, 10a: settling time on Harary graphs of edge connectivity 1 to 9, paper and robust law",
        include_str!("../../experiments/connectivity.toml"),
    ),
    (
        "qr",
        "Fig. 10b: settling time for Q/R = 0.01 to 0.2, paper and robust law",
        include_str!("../../experiments/qr.toml"),
    ),
    (
        "loss",
        "settling time under Bernoulli and Gilbert-Elliott loss of the same mean, 0 to 70 %",
        include_str!("../../experiments/loss.toml"),
    ),
    (
        "switching",
        "settling time as the leaders' graph switches among random connected graphs",
        include_str!("../../experiments/switching.toml"),
    ),
    (
        "jitter",
        "settling time with uniform delay jitter of 0 to 0.4 s around a 0.2 s delay",
        include_str!("../../experiments/jitter.toml"),
    ),
    (
        "scale",
        "settling time and GRAPE rounds for 5 to 200 rescuers, through processes",
        include_str!("../../experiments/scale.toml"),
    ),
];

/// `corral experiment`'s arguments.
#[derive(Args, Clone, Debug)]
pub struct ExperimentArgs {
    /// A built-in experiment's name (see `corral experiments`) or an experiment file.
    pub experiment: String,
    /// Trials per variant (default: the experiment's).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub trials: Option<u32>,
    /// Trials run at once (default: the machine's cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub jobs: Option<u64>,
    /// How robots talk in every trial.
    #[arg(long, default_value = "iceoryx2", value_parser = ["iceoryx2", "zenoh", "memory"])]
    pub transport: String,
    /// The first trial's seed; trial i runs with seed + i.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory; running into one that holds some trials runs only the others.
    #[arg(long, default_value = "runs/experiment")]
    pub out: PathBuf,
    /// A trial still running after this long (s) is ended and recorded as failed.
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u64).range(1..))]
    pub trial_timeout_s: u64,
    /// Lockstep deadline of a robot's answer in every trial through processes (ms). Longer
    /// than `corral run`'s: with several trials at once on a few cores, a robot that is only
    /// slow must not be held still, or the results would depend on the machine's load.
    #[arg(long, default_value_t = 5000, value_parser = clap::value_parser!(u64).range(1..))]
    pub deadline_ms: u64,
    /// Keep every trial's run directory (trace, recording, summary) under OUT/runs.
    #[arg(long)]
    pub keep_runs: bool,
    /// Run only shard K of N: the trials i (from 0) with i mod N = K - 1, every variant of
    /// trial i together; `corral merge` joins the shards' directories.
    #[arg(long, value_name = "K/N", value_parser = clap::value_parser!(Shard))]
    pub shard: Option<Shard>,
    /// Print nothing on success (no table, no progress, no file list).
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub live: crate::live::SweepLiveArgs,
}

/// `experiment.json`: the experiment as run and what came of it.
#[derive(Clone, Serialize, Deserialize)]
pub struct ExperimentReport {
    /// Its name.
    pub name: String,
    /// What it measures.
    pub description: String,
    /// The base scenario.
    pub base: String,
    /// The figure's metric.
    pub metric: String,
    /// Each axis's name and its values' labels.
    pub axes: Vec<(String, Vec<String>)>,
    /// Trials per variant.
    pub trials: u32,
    /// The seed of each trial, the same for every variant.
    pub seeds: Vec<u64>,
    /// How robots talked.
    pub transport: String,
    /// corral's version.
    pub corral_version: String,
    /// The SHA-256 of what makes the experiment itself ([`shard::SpecIdentity`]): equal for
    /// the shards of one sweep.
    #[serde(default)]
    pub spec_digest: String,
    /// What the paper says of the sweep.
    #[serde(default)]
    pub claim: String,
    /// What the paper says at a value of the first axis, by its label.
    #[serde(default)]
    pub claims: BTreeMap<String, String>,
    /// The shard these results are of, if the sweep ran as shards.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// Each variant's scenario as run (TOML).
    pub scenarios: Vec<String>,
    /// Each variant's outcome.
    pub variants: Vec<results::VariantSummary>,
    /// Trials that failed, over all variants.
    pub failed: usize,
}

/// What a finished sweep reports.
pub struct SweepOutcome {
    /// The files written.
    pub written: Vec<PathBuf>,
    /// Trials that failed (each recorded with its reason).
    pub failed: usize,
    /// Trials that ran now (the others were kept from an earlier run into the same directory).
    pub ran: usize,
    /// Whether it was interrupted before every trial ran.
    pub interrupted: bool,
    /// `experiment.json` as written.
    pub report: ExperimentReport,
}

/// Reads an experiment: a built-in's name or a file.
pub fn load(spec: &str, trials: Option<u32>, seed: u64) -> Result<Experiment, InputError> {
    let source = catalog::read(BUILT_IN, spec, "experiment")?;
    let file = (source.label.as_str(), source.dir.as_path());
    resolve(&source.name, &source.text, file, trials, seed)
}

/// Runs the experiment of `args` into `args.out` and writes its outputs.
pub fn run(args: &ExperimentArgs) -> Result<SweepOutcome> {
    let experiment = load(&args.experiment, args.trials, args.seed)?;
    let out = &args.out;
    let seeds: Vec<u64> = (0..experiment.trials as u64)
        .map(|i| args.seed + i)
        .collect();
    let mut report = ExperimentReport::of(&experiment, &seeds, &args.transport, args.shard);
    refuse_other_trials(out, &report)?;
    for sub in ["variants", "results", "runs"] {
        std::fs::create_dir_all(out.join(sub))
            .with_context(|| format!("creating {}", out.join(sub).display()))?;
    }
    let mut jobs = Vec::new();
    let mut keys = Vec::new();
    for (v, variant) in experiment.variants.iter().enumerate() {
        let scenario = out.join("variants").join(format!("{v}.toml"));
        std::fs::write(&scenario, &variant.toml)
            .with_context(|| format!("writing {}", scenario.display()))?;
        for (trial, &seed) in seeds.iter().enumerate() {
            if args.shard.is_some_and(|s| !s.holds(trial as u32)) {
                continue;
            }
            let key = format!("{v}-{trial}");
            jobs.push(TrialJob {
                scenario: scenario.clone(),
                seed,
                run_dir: out.join("runs").join(&key),
                result: out.join("results").join(format!("{key}.json")),
            });
            keys.push((v, trial as u32));
        }
    }
    let options = TrialOptions {
        transport: args.transport.clone(),
        jobs: args.jobs.map_or_else(
            || std::thread::available_parallelism().map_or(2, |n| n.get()),
            |j| j as usize,
        ),
        timeout: Duration::from_secs(args.trial_timeout_s),
        deadline_ms: args.deadline_ms,
        keep_runs: args.keep_runs,
        // No outcome comes from the trace: a removed run needs none.
        full_trace: args.keep_runs,
        extra_args: Vec::new(),
        live: args.live.chosen(jobs.len())?,
    };
    let bar = crate::progress::count_bar(&experiment.name, "trials", jobs.len() as u64);
    if args.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let labels = |v: usize| experiment.variants[v].labels.clone();
    let ran = trials::run_all(
        &jobs,
        &options,
        |index, ending, wall| {
            let (v, trial) = keys[index];
            let job = &jobs[index];
            let result = match ending {
                Ending::Done => {
                    TrialResult::read(v, labels(v), (trial, job.seed), &job.run_dir, wall)
                        .unwrap_or_else(|e| {
                            TrialResult::failed(
                                v,
                                labels(v),
                                (trial, job.seed),
                                format!("{e:#}"),
                                wall,
                            )
                        })
                }
                Ending::Failed(why) => {
                    TrialResult::failed(v, labels(v), (trial, job.seed), why, wall)
                }
            };
            trials::keep(&job.result, &result)
        },
        &bar,
    )?;
    bar.finish();
    let interrupted = trials::interrupted();
    let results: Vec<TrialResult> = jobs
        .iter()
        .filter_map(|j| trials::kept(&j.result))
        .collect();
    report.summarize(&results);
    let written = write_outputs(out, &report, &results)?;
    Ok(SweepOutcome {
        written,
        failed: report.failed,
        ran,
        interrupted,
        report,
    })
}

impl ExperimentReport {
    /// The report of `experiment` run with `seeds` through `transport` (as `shard`), before
    /// any trial: no variant summarized yet.
    fn of(experiment: &Experiment, seeds: &[u64], transport: &str, shard: Option<Shard>) -> Self {
        let mut report = ExperimentReport {
            name: experiment.name.clone(),
            description: experiment.description.clone(),
            base: experiment.base.clone(),
            metric: experiment.metric.clone(),
            axes: (experiment.axes.iter())
                .map(|a| {
                    (
                        a.name.clone(),
                        a.points.iter().map(|p| p.label.clone()).collect(),
                    )
                })
                .collect(),
            trials: experiment.trials,
            seeds: seeds.to_vec(),
            transport: transport.to_string(),
            corral_version: env!("CARGO_PKG_VERSION").to_string(),
            spec_digest: String::new(),
            claim: experiment.claim.clone(),
            claims: experiment.claims.clone(),
            shard,
            scenarios: experiment.variants.iter().map(|v| v.toml.clone()).collect(),
            variants: Vec::new(),
            failed: 0,
        };
        report.spec_digest = report.identity().digest();
        report
    }

    /// What makes this experiment itself, whatever ran it and however sharded.
    fn identity(&self) -> shard::SpecIdentity<'_> {
        shard::SpecIdentity {
            name: &self.name,
            description: &self.description,
            base: &self.base,
            metric: &self.metric,
            axes: &self.axes,
            trials: self.trials,
            seeds: &self.seeds,
            scenarios: &self.scenarios,
        }
    }

    /// Each variant's labels, in the sweep's order.
    fn variant_labels(&self) -> Vec<Vec<String>> {
        let mut grid: Vec<Vec<String>> = vec![vec![]];
        for (_, labels) in &self.axes {
            grid = (grid.into_iter())
                .flat_map(|at| {
                    labels
                        .iter()
                        .map(move |l| [at.clone(), vec![l.clone()]].concat())
                })
                .collect();
        }
        grid
    }

    /// Fills in what came of `results`: each variant's summary and the failures.
    fn summarize(&mut self, results: &[TrialResult]) {
        self.variants = results::summarize(results, &self.variant_labels());
        self.failed = results.iter().filter(|r| !r.ok()).count();
    }
}

/// Refuses to run `report`'s trials into `out` if it holds another experiment's or another
/// shard's (the results of both would be mixed).
fn refuse_other_trials(out: &Path, report: &ExperimentReport) -> Result<()> {
    let path = out.join("experiment.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(());
    };
    let there: ExperimentReport =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let shard_name =
        |s: Option<Shard>| s.map_or("the whole sweep".into(), |s| format!("shard {s}"));
    if there.spec_digest != report.spec_digest {
        bail!(
            "{} holds the trials of another experiment (or of other seeds or trials): give \
             another --out",
            out.display()
        );
    }
    if there.shard != report.shard {
        bail!(
            "{} holds the trials of {}, not of {}: give another --out",
            out.display(),
            shard_name(there.shard),
            shard_name(report.shard)
        );
    }
    Ok(())
}

/// Writes every output of the sweep into `out` from the trials kept so far; returns the paths.
fn write_outputs(
    out: &Path,
    report: &ExperimentReport,
    results: &[TrialResult],
) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let mut put = |name: &str, text: String| -> Result<()> {
        let path = out.join(name);
        let tmp = out.join(format!("{name}.tmp"));
        std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
        written.push(path);
        Ok(())
    };
    put("trials.csv", results::trials_csv(results))?;
    put("curves.csv", results::curves_csv(results))?;
    put(
        "experiment.json",
        serde_json::to_string_pretty(report)? + "\n",
    )?;
    written.push(draw_figure(out, report, results)?);
    Ok(written)
}

/// Draws `experiment.png` in `dir` from `results` as `report` describes them.
fn draw_figure(dir: &Path, report: &ExperimentReport, results: &[TrialResult]) -> Result<PathBuf> {
    let variants: Vec<Vec<String>> = report.variants.iter().map(|v| v.labels.clone()).collect();
    let spec = figure::FigureSpec {
        title: format!("{}: {}", report.name, report.description),
        axis: report
            .axes
            .iter()
            .map(|a| a.0.as_str())
            .collect::<Vec<_>>()
            .join(" / "),
        metric: &report.metric,
        curve: spec::CURVE_METRICS.contains(&report.metric.as_str()),
        variants: &variants,
    };
    let path = dir.join("experiment.png");
    figure::draw(&path, &spec, results).with_context(|| format!("drawing {}", path.display()))?;
    Ok(path)
}

/// Whether `dir` holds a sweep's outputs (rather than a run's).
pub fn is_sweep(dir: &Path) -> bool {
    dir.join("experiment.json").exists()
}

/// Reads `experiment.json` of the sweep in `dir`.
pub fn read_report(dir: &Path) -> Result<ExperimentReport> {
    let path = dir.join("experiment.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// `corral plot DIR` of a sweep: redraws `experiment.png` from its CSV files; returns its path
/// and the report.
pub fn redraw(dir: &Path) -> Result<(PathBuf, ExperimentReport)> {
    let report = read_report(dir)?;
    let results = results::read_csvs(dir)?;
    Ok((draw_figure(dir, &report, &results)?, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_built_in_experiment_resolves_with_every_variant_checked() {
        for (name, _, _) in BUILT_IN {
            let e = load(name, Some(3), 1).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(
                e.variants.len() >= 4,
                "{name}: {} variants",
                e.variants.len()
            );
            assert_eq!(e.trials, 3);
            assert!(!e.claim.is_empty(), "{name} says nothing of the paper");
        }
    }
}
