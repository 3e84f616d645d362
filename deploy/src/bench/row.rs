//! A benchmark's measurement ([`BenchRow`]), its ratios to other rows, and the table `corral
//! bench` prints.

use corral_world::pacing::RealtimeTiming;
use serde::Serialize;

/// One measurement. Fields that do not apply to a kind are left out of the JSON.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BenchRow {
    /// What was measured: `reference`, `grape`, ….
    pub kind: String,
    /// Robots in the run (targets, leaders and followers); for `grape`, leaders.
    pub n: usize,
    /// World ticks per second of wall time; for `grape`, synchronous rounds per second.
    pub ticks_per_s: Option<f64>,
    /// `n` × `ticks_per_s`: robot controller steps (for `grape`, leader rounds) per second.
    pub robot_steps_per_s: Option<f64>,
    /// Simulated seconds per wall second: `ticks_per_s` × dt.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub real_time_factor: Option<f64>,
    /// Wall time of the timed loop (s), set-up excluded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
    /// Ticks run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ticks: Option<u64>,
    /// GRAPE rounds until agreement (or the round limit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rounds: Option<usize>,
    /// Leaders among the `n` robots.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leaders: Option<usize>,
    /// Targets.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub targets: Option<usize>,
    /// Peak resident set of the largest agent process (KiB).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub agent_peak_rss_kib: Option<u64>,
    /// Peak resident set of the world process (KiB).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub world_peak_rss_kib: Option<u64>,
    /// The memory the run took: the proportional sets of the world and every agent process as
    /// they ended, summed (KiB); shared pages count once.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_pss_kib: Option<u64>,
    /// Set-up before the first tick (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub startup_s: Option<f64>,
    /// Tear-down after the last tick (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shutdown_s: Option<f64>,
    /// Wall time per tick of this row over that of the `barrier` row of the same `n`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_barrier: Option<f64>,
    /// Wall time per tick of this row over that of the `floor` row of the same `n`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_floor: Option<f64>,
    /// Wall time per tick of this row over that of the `processes` row (iceoryx2) of the same
    /// `n` and ticks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_iceoryx2: Option<f64>,
    /// Wall time per tick of this row over that of the `reference` row of the same `n` and ticks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_reference: Option<f64>,
    /// A `realtime` row's record of how closely the run kept to the wall clock.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime: Option<RealtimeTiming>,
}

/// Wall time per tick of `row` over that of `base`: `base`'s ticks/s over `row`'s.
pub(super) fn per_tick_ratio(row: &BenchRow, base: &BenchRow) -> Option<f64> {
    Some(base.ticks_per_s? / row.ticks_per_s?)
}

/// A table cell: the value, or `-` where it does not apply.
fn shown(v: Option<impl std::fmt::Display>) -> String {
    v.map_or_else(|| "-".into(), |v| v.to_string())
}

/// A table cell for a float with `digits` decimals.
fn fixed(v: Option<f64>, digits: usize) -> String {
    shown(v.map(|v| format!("{v:.digits$}")))
}

/// The rows as a plain-text table.
pub fn table(rows: &[BenchRow]) -> String {
    let mut out = format!(
        "{:<10} {:>7} {:>7} {:>8} {:>9} {:>12} {:>14} {:>10} {:>9} {:>9} {:>9} {:>9} {:>8} {:>9} {:>9} {:>9} {:>9} {:>8}\n",
        "kind",
        "n",
        "ticks",
        "rounds",
        "wall_s",
        "ticks/s",
        "robot-steps/s",
        "x realtime",
        "setup_s",
        "down_s",
        "agent_kib",
        "world_kib",
        "pss_mib",
        "x barrier",
        "x floor",
        "x ref",
        "x iox2",
        "on_time%"
    );
    for r in rows {
        out += &format!(
            "{:<10} {:>7} {:>7} {:>8} {:>9} {:>12} {:>14} {:>10} {:>9} {:>9} {:>9} {:>9} {:>8} {:>9} {:>9} {:>9} {:>9} {:>8}\n",
            r.kind,
            r.n,
            shown(r.ticks),
            shown(r.rounds),
            fixed(r.wall_s, 3),
            fixed(r.ticks_per_s, 1),
            shown(r.robot_steps_per_s.map(|v| format!("{v:.3e}"))),
            fixed(r.real_time_factor, 1),
            fixed(r.startup_s, 2),
            fixed(r.shutdown_s, 2),
            shown(r.agent_peak_rss_kib),
            shown(r.world_peak_rss_kib),
            fixed(r.run_pss_kib.map(|kib| kib as f64 / 1024.0), 1),
            fixed(r.vs_barrier, 2),
            fixed(r.vs_floor, 2),
            fixed(r.vs_reference, 2),
            fixed(r.vs_iceoryx2, 2),
            fixed(
                r.realtime
                    .as_ref()
                    .and_then(RealtimeTiming::on_time_share)
                    .map(|share| 100.0 * share),
                1
            ),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_per_tick_ratio_is_the_base_rate_over_the_row_rate() {
        let rate = |ticks_per_s| BenchRow {
            ticks_per_s: Some(ticks_per_s),
            ..BenchRow::default()
        };
        // A row at 100 ticks/s spends 4x the wall time per tick of a base at 400 ticks/s.
        assert_eq!(per_tick_ratio(&rate(100.0), &rate(400.0)), Some(4.0));
        assert_eq!(per_tick_ratio(&BenchRow::default(), &rate(400.0)), None);
    }
}
