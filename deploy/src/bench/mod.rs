//! `corral bench`: how fast the runtime steps robots and how fast GRAPE converges, as a table
//! and as `bench.json` (a list of [`BenchRow`]s, one kind of measurement per function).
//!
//! | kind | what is timed |
//! | --- | --- |
//! | `reference` | the tick loop of the in-process reference (world + every agent over the in-memory transport) |
//! | `grape` | Algorithm 1 in synchronous rounds ([`run_synchronous`](corral_agent::grape::run_synchronous)) until agreement |
//! | `processes` | the lockstep run through one process per robot ([`run_through_processes`](crate::run::run_through_processes)) |
//! | `idle` | the same run with every robot's process answering a zero control (`corral-idle-agent`): the run's skeleton |
//! | `barrier` | the bare iceoryx2 lockstep barrier ([`barrier_world`](broker_free_net::iceoryx::barrier::barrier_world)): events one by one, with one process per peer |
//! | `floor` | the broadcast wake-up alone ([`floor_world`](broker_free_net::floor::floor_world)): one futex wake per tick, with one process per peer and no work |
//! | `realtime` | the `processes` team on the realtime clock: whether the robots' answers keep up with ticks of dt of wall time |
//!
//! The `processes` sizes also get `reference`, `idle`, `barrier` and `floor` rows of the same
//! scenario and tick count; the `processes` rows carry their per-tick cost relative to the
//! barrier, the floor and the reference, the `idle` rows theirs relative to the barrier and the
//! floor, the `barrier` rows theirs relative to the floor. `--kinds bare` runs the `barrier`
//! and `floor` rows alone.

mod barrier;
mod grape;
mod interrupt;
mod processes;
mod reference;
mod row;

use std::path::{Path, PathBuf};

use anyhow::Context;

pub use barrier::{barrier_row, floor_row};
pub use grape::{grape_row, grape_rows};
pub use processes::{bare_rows, process_rows, realtime_rows, zenoh_rows};
pub use reference::{reference_row, reference_rows, reference_scenario};
pub use row::{BenchRow, table};

/// `corral bench`'s arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Fewer ticks per size and smaller GRAPE instances (a smoke run).
    #[arg(long)]
    pub quick: bool,
    /// Directory to write bench.json into.
    #[arg(long, default_value = "bench")]
    pub out: PathBuf,
    /// Which kinds of rows to measure (`processes` also measures its `reference`, `idle`,
    /// `barrier` and `floor` rows of the same sizes).
    #[arg(long, value_delimiter = ',', default_values_t = BenchKind::ALL)]
    pub kinds: Vec<BenchKind>,
    /// Team sizes of the `processes` and `realtime` rows, instead of 10, 50, 100, 200 and 500
    /// (the first two with `--quick`): 4 (a target and three leaders) to 2,000 robots.
    #[arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u64).range(4..=2_000))]
    pub sizes: Option<Vec<u64>>,
    /// Ticks of every `processes` row and of its `reference`, `idle`, `barrier` and `floor` rows, instead
    /// of about 200,000 robot-ticks per size (20,000 with `--quick`), and of every `realtime`
    /// row, instead of 1,000 (200 with `--quick`): 1 to 10,000,000.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    pub ticks: Option<u64>,
    /// `zenoh`: the `processes` rows become a `reference`, a `processes` (iceoryx2) and a
    /// `zenoh` row per size (the robots over Zenoh on loopback), with the ratios between them.
    #[arg(long, default_value = "iceoryx2", value_parser = ["iceoryx2", "zenoh"])]
    pub transport: String,
}

/// A group of rows of `corral bench`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchKind {
    /// Lockstep runs through processes beside the in-process reference, idle agents, the bare
    /// barrier and the floor.
    Processes,
    /// The in-process reference alone, up to 10,000 robots.
    Reference,
    /// GRAPE clustering alone.
    Grape,
    /// The `processes` team on the realtime clock: the share of answers that keep up.
    Realtime,
    /// The bare iceoryx2 barrier and the floor alone, at the sizes and ticks of the
    /// `processes` rows (what this machine's IPC costs, without any robot).
    Bare,
}

impl BenchKind {
    const ALL: [BenchKind; 4] = [
        BenchKind::Processes,
        BenchKind::Realtime,
        BenchKind::Reference,
        BenchKind::Grape,
    ];
}

/// The name on the command line (clap's, so that it is spelled in one place).
impl std::fmt::Display for BenchKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match clap::ValueEnum::to_possible_value(self) {
            Some(value) => f.write_str(value.get_name()),
            None => Ok(()),
        }
    }
}

/// Writes `rows` as `bench.json` into `out`.
fn write_rows(rows: &[BenchRow], out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let path = out.join("bench.json");
    let text = serde_json::to_string_pretty(rows)?;
    std::fs::write(&path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

/// Runs `corral bench`: every kind's rows, printed as a table and written to `bench.json`.
pub fn run(args: &BenchArgs) -> anyhow::Result<Vec<BenchRow>> {
    // Process rows first: a child's peak RSS from `wait4` counts the pages it was forked with,
    // so they run while this process is still small.
    let wants = |kind| args.kinds.contains(&kind);
    let mut rows = Vec::new();
    let sizes = args.sizes.as_deref();
    if wants(BenchKind::Processes) && args.transport == "zenoh" {
        rows.extend(zenoh_rows(args.quick, sizes, args.ticks, &args.out)?);
    } else if wants(BenchKind::Processes) {
        rows.extend(process_rows(args.quick, sizes, args.ticks, &args.out)?);
    }
    if wants(BenchKind::Bare) && !wants(BenchKind::Processes) {
        rows.extend(bare_rows(args.quick, sizes, args.ticks)?);
    }
    if wants(BenchKind::Realtime) {
        rows.extend(realtime_rows(args.quick, sizes, args.ticks, &args.out)?);
    }
    if wants(BenchKind::Reference) {
        rows.extend(reference_rows(args.quick)?);
    }
    if wants(BenchKind::Grape) {
        rows.extend(grape_rows(args.quick)?);
    }
    print!("{}", table(&rows));
    write_rows(&rows, &args.out)?;
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_and_sizes_parse_and_impossible_sizes_are_refused() {
        use clap::Parser;
        use clap::error::ErrorKind::{InvalidValue, ValueValidation};
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            bench: BenchArgs,
        }
        let parse = |args: &[&str]| {
            Cli::try_parse_from(std::iter::once("bench").chain(args.iter().copied()))
                .map(|c| c.bench)
        };
        let all = parse(&[]).expect("defaults");
        assert_eq!(all.kinds, BenchKind::ALL);
        assert_eq!((all.sizes, all.ticks), (None, None));
        let some = parse(&[
            "--kinds",
            "processes,grape",
            "--sizes",
            "4,500",
            "--ticks",
            "8000",
        ])
        .expect("valid");
        assert_eq!(some.kinds, [BenchKind::Processes, BenchKind::Grape]);
        let bare = parse(&["--kinds", "bare"]).expect("valid");
        assert_eq!(bare.kinds, [BenchKind::Bare]);
        assert_eq!(some.sizes, Some(vec![4, 500]));
        assert_eq!(some.ticks, Some(8_000));
        for (bad, kind) in [
            (&["--sizes", "3"][..], ValueValidation),
            (&["--sizes", "2001"], ValueValidation),
            (&["--sizes", "ten"], ValueValidation),
            (&["--kinds", "barrier"], InvalidValue),
            (&["--kinds", "floor"], InvalidValue),
            (&["--ticks", "0"], ValueValidation),
            (&["--ticks", "10000001"], ValueValidation),
        ] {
            let error = parse(bad).expect_err("refused");
            assert_eq!(error.kind(), kind, "{bad:?}");
        }
    }
}
