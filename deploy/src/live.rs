//! The command-line options of the live view: `--live [ADDR:PORT]`, which has the world serve
//! the run over the Foxglove WebSocket protocol, and `--pace X`, which holds a lockstep run to
//! X simulated seconds per wall second so that a person can watch it.

use std::net::SocketAddr;

use anyhow::bail;
use clap::Args;

use crate::trials::LiveTrial;

/// Where `--live` serves when given no address: Foxglove's default for a WebSocket connection.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// `--live` and `--pace`, shared by `run`, `experiment` and `stress`.
#[derive(Args, Clone, Debug, Default)]
pub struct LiveArgs {
    /// Serve the run live over the Foxglove WebSocket protocol on ADDR:PORT (default
    /// 127.0.0.1:8765; port 0 takes a free port, printed). Foxglove: Open connection →
    /// Foxglove WebSocket → ws://localhost:8765.
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = DEFAULT_ADDR)]
    pub live: Option<SocketAddr>,
    /// Hold a lockstep run to X simulated seconds per wall second (a number > 0; default 1 with
    /// --live, as fast as it goes without). Only waits between ticks: the run is unchanged.
    #[arg(long, value_name = "X", value_parser = parse_pace, allow_negative_numbers = true)]
    pub pace: Option<f64>,
}

/// `--live`, `--pace` and `--live-trial` of a sweep (`experiment`, `stress`): one trial is
/// served live and paced, the others run as usual.
#[derive(Args, Clone, Debug, Default)]
pub struct SweepLiveArgs {
    #[command(flatten)]
    pub live: LiveArgs,
    /// With --live: serve the K-th trial (0 = the first; an experiment's in trials.csv order, a
    /// stress run's in --seeds order).
    #[arg(long, value_name = "K", default_value_t = 0, requires = "live")]
    pub live_trial: usize,
}

impl SweepLiveArgs {
    /// The trial to serve live among `trials`, if any; says on standard error where it is
    /// served.
    pub fn chosen(&self, trials: usize) -> anyhow::Result<Option<LiveTrial>> {
        let Some(addr) = self.live.live else {
            if self.live.pace.is_some() {
                bail!("--pace in a sweep paces the trial served live: give --live too");
            }
            return Ok(None);
        };
        if self.live_trial >= trials {
            bail!(
                "--live-trial {}: the sweep has {trials} trials (0 to {})",
                self.live_trial,
                trials.saturating_sub(1)
            );
        }
        eprintln!(
            "corral: trial {} is served live on ws://{addr} when it runs",
            self.live_trial
        );
        Ok(Some(LiveTrial {
            index: self.live_trial,
            args: self.live.run_args(),
        }))
    }
}

impl LiveArgs {
    /// The pace a lockstep run keeps: `--pace`, else 1 when served live, else none.
    pub fn lockstep_pace(&self) -> Option<f64> {
        self.pace.or(self.live.map(|_| 1.0))
    }

    /// The `corral run` arguments that say the same.
    pub fn run_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if let Some(addr) = self.live {
            args.extend(["--live".to_string(), addr.to_string()]);
        }
        if let Some(pace) = self.pace {
            args.extend(["--pace".to_string(), pace.to_string()]);
        }
        args
    }

    /// Whether either option is given.
    pub fn any(&self) -> bool {
        self.live.is_some() || self.pace.is_some()
    }
}

fn parse_pace(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!(
            "expected simulated seconds per wall second, a finite number > 0, got {s:?}"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pace_is_a_finite_positive_number() {
        assert_eq!(parse_pace("0.5"), Ok(0.5));
        for bad in ["0", "-1", "inf", "NaN", "fast", ""] {
            assert!(parse_pace(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn live_without_pace_paces_at_one() {
        let live = LiveArgs {
            live: Some(DEFAULT_ADDR.parse().unwrap()),
            pace: None,
        };
        assert_eq!(live.lockstep_pace(), Some(1.0));
        assert_eq!(LiveArgs::default().lockstep_pace(), None);
        assert_eq!(live.run_args(), ["--live", DEFAULT_ADDR]);
    }
}
