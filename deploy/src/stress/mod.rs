//! `corral stress`: a profile's disturbances on a team, one real run per seed (through
//! processes unless asked otherwise), then the team's invariants checked from each run's own
//! outputs ([`invariants`]). Writes `stress.json`, `stress.png` and a table; passes only if
//! every seed does, and names every failing seed with the command that reruns it alone.

mod generate;
mod invariants;
mod profile;
mod report;

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;

pub use invariants::{SeedOutcome, Verdict};
pub use profile::BUILT_IN;
pub use report::StressReport;

use crate::trials::{self, Ending, TrialJob, TrialOptions};
use generate::{SeedScenario, final_graph};
use invariants::RunFacts;

/// `corral stress`'s arguments.
#[derive(Args, Clone, Debug)]
pub struct StressArgs {
    /// A built-in profile's name (see `--list`), a profile file or a scenario file.
    #[arg(required_unless_present = "list")]
    pub profile: Option<String>,
    /// List the built-in profiles.
    #[arg(long)]
    pub list: bool,
    /// The seeds, A..B (both included) or one seed.
    #[arg(long, default_value = "1..3", value_parser = parse_seeds)]
    pub seeds: SeedRange,
    /// Runs at once (default: the machine's cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub jobs: Option<u64>,
    /// Leaders and followers of the team (the profile's spawned groups are resized).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub robots: Option<u64>,
    /// How robots talk.
    #[arg(long, default_value = "iceoryx2", value_parser = ["iceoryx2", "zenoh", "memory"])]
    pub transport: String,
    /// How the world's clock advances: `realtime` adds the machine's own load as a disturbance.
    #[arg(long, default_value = "lockstep", value_parser = ["lockstep", "realtime"])]
    pub clock: String,
    /// Output directory (default: runs/stress/PROFILE).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep the run directory of every seed (a failed seed's is always kept).
    #[arg(long)]
    pub keep_runs: bool,
    /// A run still going after this long (s) is ended and its seed fails (default: the
    /// profile's `run_timeout_s`, else 900).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub run_timeout_s: Option<u64>,
    /// Lockstep deadline of a robot's answer (ms): long, so that a robot only slow on a loaded
    /// machine is not held still and the outcome stays the seed's.
    #[arg(long, default_value_t = 5000, value_parser = clap::value_parser!(u64).range(1..))]
    pub deadline_ms: u64,
    #[command(flatten)]
    pub live: crate::live::SweepLiveArgs,
}

/// Seeds A..B, both included.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SeedRange {
    /// The first.
    pub first: u64,
    /// The last.
    pub last: u64,
}

fn parse_seeds(s: &str) -> Result<SeedRange, String> {
    let number = |t: &str| {
        t.trim()
            .parse::<u64>()
            .map_err(|_| format!("expected a seed or A..B, got {s:?}"))
    };
    let (first, last) = match s.split_once("..") {
        Some((a, b)) => (number(a)?, number(b.trim_start_matches('='))?),
        None => (number(s)?, number(s)?),
    };
    if last < first {
        return Err(format!("expected A..B with A <= B, got {s:?}"));
    }
    Ok(SeedRange { first, last })
}

/// What a stress run ends with.
pub struct StressOutcome {
    /// The report, as written to `stress.json`.
    pub report: StressReport,
    /// The table printed.
    pub table: String,
    /// Each failing seed: what failed and how to rerun it.
    pub failures: Vec<String>,
    /// The files written.
    pub written: Vec<PathBuf>,
    /// Whether it was interrupted before every seed ran.
    pub interrupted: bool,
}

/// Runs `args`' profile over its seeds and checks every run.
pub fn run(args: &StressArgs) -> Result<StressOutcome> {
    let spec = args.profile.as_deref().context("a profile is needed")?;
    let profile = profile::load(spec)?;
    if profile.rogue && args.transport != "iceoryx2" {
        bail!(
            "{}: the rogue floods the robots' iceoryx2 services: expected --transport iceoryx2",
            profile.file
        );
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs/stress").join(&profile.name));
    for sub in ["scenarios", "results", "runs"] {
        std::fs::create_dir_all(out.join(sub))
            .with_context(|| format!("creating {}", out.join(sub).display()))?;
    }
    let seeds: Vec<u64> = (args.seeds.first..=args.seeds.last).collect();
    let robots = args.robots.map(|n| n as usize);
    let mut runs: Vec<SeedScenario> = Vec::with_capacity(seeds.len());
    let mut jobs = Vec::with_capacity(seeds.len());
    for &seed in &seeds {
        let s = generate::for_seed(&profile, seed, robots)?;
        let path = out.join("scenarios").join(format!("seed-{seed}.toml"));
        std::fs::write(&path, &s.toml).with_context(|| format!("writing {}", path.display()))?;
        jobs.push(TrialJob {
            scenario: path,
            seed,
            run_dir: out.join("runs").join(format!("seed-{seed}")),
            result: out.join("results").join(format!("seed-{seed}.json")),
        });
        runs.push(s);
    }
    let mut extra_args = vec!["--clock".to_string(), args.clock.clone()];
    if profile.rogue {
        let rogue = std::env::current_exe()
            .context("finding the corral executable")?
            .with_file_name("corral-rogue");
        extra_args.extend(["--extra-program".to_string(), rogue.display().to_string()]);
    }
    let options = TrialOptions {
        transport: args.transport.clone(),
        jobs: args.jobs.map_or_else(
            || std::thread::available_parallelism().map_or(2, |n| n.get()),
            |j| j as usize,
        ),
        timeout: Duration::from_secs(run_timeout_s(args, &profile)),
        deadline_ms: args.deadline_ms,
        // Every run's directory stays until its invariants are checked; no invariant reads the
        // trace, and a failing seed's rerun command writes it whole.
        keep_runs: true,
        full_trace: args.keep_runs,
        extra_args,
        live: args.live.chosen(jobs.len())?,
    };
    let bar = crate::progress::count_bar(
        &format!("stress {}", profile.name),
        "runs",
        jobs.len() as u64,
    );
    trials::run_all(
        &jobs,
        &options,
        |index, ending, _wall| {
            let (job, s) = (&jobs[index], &runs[index]);
            let (final_hops, cut_apart) = final_graph(s, job.seed);
            let facts = RunFacts {
                scenario: &s.scenario,
                disturbances: s.last_disturbance,
                final_hops,
                cut_apart,
                failure: match ending {
                    Ending::Done => None,
                    Ending::Failed(why) => Some(why),
                },
                through_processes: args.transport != "memory",
            };
            let outcome = invariants::check(&job.run_dir, job.seed, &facts);
            if outcome.passed && !args.keep_runs {
                let _ = std::fs::remove_dir_all(&job.run_dir);
            }
            trials::keep(&job.result, &outcome)
        },
        &bar,
    )?;
    bar.finish();
    let interrupted = trials::interrupted();
    let outcomes: Vec<SeedOutcome> = jobs
        .iter()
        .filter_map(|j| trials::kept(&j.result))
        .collect();
    let failures = outcomes
        .iter()
        .filter(|o| !o.passed)
        .map(|o| failure_note(o, args, &profile.name, &out))
        .collect();
    let passed = outcomes.iter().filter(|o| o.passed).count();
    let report = StressReport {
        profile: profile.name.clone(),
        description: profile.description.clone(),
        transport: args.transport.clone(),
        clock: args.clock.clone(),
        failed: outcomes.len() - passed,
        passed,
        seeds: outcomes,
    };
    let json = out.join("stress.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", json.display()))?;
    let png = out.join("stress.png");
    report::draw(&png, &report).with_context(|| format!("drawing {}", png.display()))?;
    Ok(StressOutcome {
        table: report::table(&report),
        report,
        failures,
        written: vec![json, png],
        interrupted,
    })
}

/// How long one run may take (s): `--run-timeout-s`, else the profile's, else 900.
fn run_timeout_s(args: &StressArgs, profile: &profile::Profile) -> u64 {
    args.run_timeout_s.or(profile.run_timeout_s).unwrap_or(900)
}

/// What failed on a seed, and the command that reruns it alone with its run directory kept.
fn failure_note(o: &SeedOutcome, args: &StressArgs, profile: &str, out: &Path) -> String {
    let failed: Vec<String> = (o.invariants.iter())
        .filter(|(_, v)| !v.passed)
        .map(|(name, v)| format!("{name}: {}", v.detail))
        .collect();
    let spec = args.profile.as_deref().unwrap_or(profile);
    let robots = args
        .robots
        .map_or(String::new(), |n| format!(" --robots {n}"));
    format!(
        "seed {} failed ({})\n  run kept in {}\n  rerun: corral stress {spec} --seeds {s}..{s}{robots} --transport {} --clock {} --keep-runs --out {}",
        o.seed,
        failed.join("; "),
        out.join("runs").join(format!("seed-{}", o.seed)).display(),
        args.transport,
        args.clock,
        out.join(format!("rerun-{}", o.seed)).display(),
        s = o.seed,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Command {
        #[command(flatten)]
        stress: StressArgs,
    }

    #[test]
    fn the_run_timeout_is_the_commands_else_the_profiles_else_900_s() {
        let timeout = |line: &[&str]| {
            let args = Command::try_parse_from(line).unwrap().stress;
            run_timeout_s(
                &args,
                &profile::load(args.profile.as_deref().unwrap()).unwrap(),
            )
        };
        assert_eq!(timeout(&["stress", "crowd"]), 3600);
        assert_eq!(timeout(&["stress", "crowd", "--run-timeout-s", "5"]), 5);
        assert_eq!(timeout(&["stress", "partition"]), 900);
    }

    #[test]
    fn seeds_read_as_a_range_or_one_and_bad_ones_are_refused() {
        assert_eq!(parse_seeds("1..50"), Ok(SeedRange { first: 1, last: 50 }));
        assert_eq!(parse_seeds("7"), Ok(SeedRange { first: 7, last: 7 }));
        assert_eq!(parse_seeds("2..=3"), Ok(SeedRange { first: 2, last: 3 }));
        for bad in ["", "a..b", "5..2", "1..", "-1"] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }
}
