//! The table a sweep ends with at the terminal (and `corral plot DIR` of a sweep prints): per
//! variant the trials settled of all, the median and quartiles of the settling time and of
//! the figure's metric, and the paper's claim beside — every number read from the
//! experiment's report, as `experiment.json` holds it.

use std::fmt::Write as _;

use super::ExperimentReport;
use super::results::{Spread, VariantSummary};
use super::spec::CURVE_METRICS;

/// The settling time's column in `trials.csv`.
const SETTLING: &str = "settling_time_s";

/// The scalar the table shows for the figure's `metric` besides the settling time: a curve's
/// final value, a scalar itself, nothing for the settling time.
fn second_metric(metric: &str) -> Option<String> {
    if CURVE_METRICS.contains(&metric) {
        Some(format!("{metric}_final"))
    } else {
        (metric != SETTLING).then(|| metric.to_string())
    }
}

/// A value with three significant digits (at least the units), plain up from 0.001.
pub fn number(x: f64) -> String {
    let magnitude = x.abs();
    if magnitude != 0.0 && magnitude < 1e-3 {
        return format!("{x:.2e}");
    }
    let decimals = match magnitude {
        m if m >= 100.0 => 0,
        m if m >= 10.0 => 1,
        m if m >= 1.0 => 2,
        _ => 3,
    };
    format!("{x:.decimals$}")
}

/// `median [q1, q3]` of a spread, or a dash where no trial has a value.
fn spread_cell(s: Option<&Spread>) -> String {
    s.map_or("-".into(), |s| {
        format!("{} [{}, {}]", number(s.median), number(s.q1), number(s.q3))
    })
}

/// `settled/total`, with the failed trials named where there are any.
fn settled_cell(v: &VariantSummary) -> String {
    let settled = v.stats.get(SETTLING).map_or(0, |s| s.count);
    let total = v.ok + v.failed;
    match v.failed {
        0 => format!("{settled}/{total}"),
        f => format!("{settled}/{total} ({f} failed)"),
    }
}

/// Rows of cells laid out in columns two spaces apart, the last column unpadded.
fn layout(rows: &[Vec<String>]) -> String {
    let columns = rows.iter().map(Vec::len).max().unwrap_or(0);
    let widths: Vec<usize> = (0..columns)
        .map(|c| {
            (rows.iter())
                .filter_map(|r| r.get(c))
                .map(|s| s.chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    for row in rows {
        let mut line = String::new();
        for (c, cell) in row.iter().enumerate() {
            if c + 1 == row.len() {
                line += cell;
            } else {
                let _ = write!(line, "{cell:<width$}  ", width = widths[c]);
            }
        }
        out += line.trim_end();
        out.push('\n');
    }
    out
}

/// The table of `report`.
pub fn render(report: &ExperimentReport) -> String {
    let second = second_metric(&report.metric);
    let claims = !report.claims.is_empty();
    let mut header: Vec<String> = report.axes.iter().map(|a| a.0.clone()).collect();
    header.push("settled".into());
    header.push(format!("{SETTLING} median [q1, q3]"));
    if let Some(m) = &second {
        header.push(format!("{m} median [q1, q3]"));
    }
    if claims {
        header.push("the paper".into());
    }
    let mut rows = vec![header];
    let mut previous_first: Option<&str> = None;
    for v in &report.variants {
        let mut row = v.labels.clone();
        row.push(settled_cell(v));
        row.push(spread_cell(v.stats.get(SETTLING)));
        if let Some(m) = &second {
            row.push(spread_cell(v.stats.get(m)));
        }
        if claims {
            // Beside the first row of each value of the first axis.
            let first = v.labels.first().map(String::as_str);
            let said = (first != previous_first)
                .then(|| first.and_then(|l| report.claims.get(l)))
                .flatten();
            row.push(said.cloned().unwrap_or_default());
            previous_first = first;
        }
        rows.push(row);
    }
    let mut out = format!("{}: {}\n", report.name, report.description);
    let _ = writeln!(
        out,
        "{} trials per variant, seeds {}, through {}",
        report.trials,
        seeds_range(&report.seeds),
        report.transport,
    );
    out += &layout(&rows);
    if !report.claim.is_empty() {
        let _ = writeln!(out, "the paper: {}", report.claim);
    }
    out
}

/// `a-b` for consecutive seeds, else the list.
fn seeds_range(seeds: &[u64]) -> String {
    match (seeds.first(), seeds.last()) {
        (Some(a), Some(b)) if seeds.windows(2).all(|w| w[1] == w[0] + 1) && a != b => {
            format!("{a}-{b}")
        }
        _ => seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", "),
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;

    fn spread(median: f64) -> Spread {
        Spread {
            count: 3,
            min: median - 2.0,
            q1: median - 1.0,
            median,
            q3: median + 1.0,
            max: median + 2.0,
        }
    }

    fn variant(labels: &[&str], settling: Option<f64>, failed: usize) -> VariantSummary {
        let mut stats = BTreeMap::new();
        if let Some(s) = settling {
            stats.insert(SETTLING.to_string(), spread(s));
        }
        stats.insert("formation_error_final".to_string(), spread(0.25));
        VariantSummary {
            labels: labels.iter().map(|l| l.to_string()).collect(),
            ok: 3,
            failed,
            missing: BTreeMap::new(),
            stats,
        }
    }

    fn report() -> ExperimentReport {
        ExperimentReport {
            name: "delay".into(),
            description: "Fig. 8".into(),
            base: "rescue10".into(),
            metric: "formation_error".into(),
            axes: vec![
                ("delay (s)".into(), vec!["0".into(), "1".into()]),
                ("law".into(), vec!["paper".into(), "robust".into()]),
            ],
            trials: 3,
            seeds: vec![1, 2, 3],
            transport: "memory".into(),
            corral_version: "0".into(),
            spec_digest: String::new(),
            claim: "decays within 15 s".into(),
            claims: [("0".to_string(), "within 15 s".to_string())].into(),
            shard: None,
            scenarios: Vec::new(),
            variants: vec![
                variant(&["0", "paper"], Some(34.04), 0),
                variant(&["0", "robust"], Some(17.7), 0),
                variant(&["1", "paper"], None, 1),
                variant(&["1", "robust"], Some(26.6), 0),
            ],
            failed: 1,
        }
    }

    #[test]
    fn numbers_keep_three_significant_digits() {
        let cases = [
            (34.04, "34.0"),
            (0.0, "0.000"),
            (0.25, "0.250"),
            (123.4, "123"),
            (2.345, "2.35"),
            (0.0000123, "1.23e-5"),
        ];
        for (x, s) in cases {
            assert_eq!(number(x), s);
        }
    }

    #[test]
    fn a_row_per_variant_with_the_claim_beside_its_first_value() {
        let table = render(&report());
        let lines: Vec<&str> = table.lines().collect();
        assert!(lines[0].starts_with("delay: Fig. 8"));
        assert!(
            lines[1].contains("seeds 1-3, through memory"),
            "{}",
            lines[1]
        );
        let header = lines[2];
        for column in [
            "delay (s)",
            "law",
            "settled",
            "formation_error_final",
            "the paper",
        ] {
            assert!(header.contains(column), "{column} missing: {header}");
        }
        let row = |i: usize| {
            lines[3 + i]
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ")
        };
        assert_eq!(
            row(0),
            "0 paper 3/3 34.0 [33.0, 35.0] 0.250 [-0.750, 1.25] within 15 s"
        );
        assert_eq!(
            row(1),
            "0 robust 3/3 17.7 [16.7, 18.7] 0.250 [-0.750, 1.25]"
        );
        assert_eq!(row(2), "1 paper 0/4 (1 failed) - 0.250 [-0.750, 1.25]");
        assert_eq!(lines.last(), Some(&"the paper: decays within 15 s"));
        // Columns line up: every row's settled cell starts where the header's does.
        let at = header.find("settled").unwrap();
        assert!(
            lines[3..7]
                .iter()
                .all(|l| l[at..].starts_with(char::is_numeric))
        );
    }

    #[test]
    fn a_scalar_metric_other_than_the_settling_time_gets_its_own_column() {
        assert_eq!(
            second_metric("grape_rounds").as_deref(),
            Some("grape_rounds")
        );
        assert_eq!(second_metric("settling_time_s"), None);
        assert_eq!(
            second_metric("slot_error").as_deref(),
            Some("slot_error_final")
        );
        assert_eq!(seeds_range(&[4, 7]), "4, 7");
    }
}
