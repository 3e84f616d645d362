//! What a sweep keeps of each trial and what it makes of them all: one row per trial
//! (`trials.csv`), each trial's errors at 10 Hz of simulated time (`curves.csv`), and per
//! variant the median, quartiles and range of every metric (`experiment.json`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::spec::{CURVE_METRICS, SCALAR_METRICS};

/// The columns of `trials.csv` before its metrics.
const LEADING_COLUMNS: [&str; 4] = ["value", "value2", "trial", "seed"];
/// The columns of `trials.csv` after its metrics.
const TRAILING_COLUMNS: [&str; 4] = ["nash_stable", "wall_s", "status", "variant"];

/// The columns of `trials.csv`, in order: the trial, every one of [`SCALAR_METRICS`], then
/// how the trial went.
pub fn trial_columns() -> Vec<&'static str> {
    [&LEADING_COLUMNS[..], &SCALAR_METRICS, &TRAILING_COLUMNS].concat()
}

/// The header of `curves.csv`.
pub const CURVE_HEADER: &str = "value,value2,trial,t,formation_error,slot_error,containment_error";

/// One sample of a trial's curve (10 Hz of simulated time); a value that does not exist then
/// (no agreed partition, no active follower) is `None`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Simulated time (s).
    pub t: f64,
    /// ‖ξ_L‖ of eq. (15), from the camera (m).
    pub formation_error: Option<f64>,
    /// The leaders' RMS distance to their slots (m).
    pub slot_error: Option<f64>,
    /// ‖ς_F‖ of eq. (23), from the camera (m).
    pub containment_error: Option<f64>,
}

/// What a sweep keeps of one trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// The variant's index in the experiment.
    pub variant: usize,
    /// The variant's labels, one per axis.
    pub labels: Vec<String>,
    /// The trial's index within its variant.
    pub trial: u32,
    /// Its seed.
    pub seed: u64,
    /// `ok`, or why not.
    pub status: String,
    /// Wall time of the whole `corral run` (s).
    pub wall_s: f64,
    /// The scalar metrics ([`SCALAR_METRICS`]); `None` where there is no value (no settling).
    pub metrics: BTreeMap<String, Option<f64>>,
    /// Whether the final partition is Nash stable (Definition 1).
    pub nash_stable: Option<bool>,
    /// The errors at 10 Hz.
    pub curve: Vec<CurvePoint>,
}

impl TrialResult {
    /// A trial that did not produce a run: only its status.
    pub fn failed(
        variant: usize,
        labels: Vec<String>,
        (trial, seed): (u32, u64),
        status: String,
        wall_s: f64,
    ) -> Self {
        TrialResult {
            variant,
            labels,
            trial,
            seed,
            status,
            wall_s,
            metrics: BTreeMap::new(),
            nash_stable: None,
            curve: Vec::new(),
        }
    }

    /// A finished trial, read from its run directory `dir`: `summary.json` and `errors.csv`.
    pub fn read(
        variant: usize,
        labels: Vec<String>,
        (trial, seed): (u32, u64),
        dir: &Path,
        wall_s: f64,
    ) -> Result<Self> {
        let path = dir.join("summary.json");
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let s: Value =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let number = |path: &[&str]| path.iter().fold(&s, |v, k| &v[*k]).as_f64();
        let metrics = SCALAR_METRICS
            .iter()
            .map(|&m| {
                let value = match m {
                    "settling_time_s" => number(&["formation_error", "settling_time_s"]),
                    "formation_error_final" => number(&["formation_error", "final"]),
                    "formation_error_max" => number(&["formation_error", "max"]),
                    "slot_error_final" => number(&["formation_error", "slot_final"]),
                    "containment_error_final" => number(&["containment", "error_final"]),
                    "followers_inside_hull" => number(&["containment", "followers_inside_hull"]),
                    "collisions" => number(&["safety", "collisions"]),
                    "min_robot_distance" => number(&["safety", "min_robot_distance"]),
                    "grape_rounds" => number(&["grape", "rounds"]),
                    "leader_saturated_share" => number(&["control", "leaders", "saturated_share"]),
                    "leader_reversals_per_s" => number(&["control", "leaders", "reversals_per_s"]),
                    other => unreachable!("a scalar metric without a source: {other}"),
                };
                (m.to_string(), value)
            })
            .collect();
        Ok(TrialResult {
            variant,
            labels,
            trial,
            seed,
            status: "ok".into(),
            wall_s,
            metrics,
            nash_stable: s["grape"]["nash_stable"].as_bool(),
            curve: read_curve(&dir.join("errors.csv"), s["dt"].as_f64().unwrap_or(0.01))?,
        })
    }

    /// Whether the trial ran to its end.
    pub fn ok(&self) -> bool {
        self.status == "ok"
    }
}

/// `errors.csv` of a run with ticks of `dt`, one row per 0.1 s of simulated time.
fn read_curve(path: &Path, dt: f64) -> Result<Vec<CurvePoint>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let every = ((0.1 / dt).round() as usize).max(1);
    let value = |f: &str| f.parse::<f64>().ok().filter(|v| v.is_finite());
    text.lines()
        .skip(1)
        .step_by(every)
        .enumerate()
        .map(|(i, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let t = f.first().and_then(|t| t.parse().ok()).ok_or_else(|| {
                anyhow::anyhow!("{}, line {}: no time", path.display(), i * every + 2)
            })?;
            Ok(CurvePoint {
                t,
                formation_error: f.get(1).and_then(|v| value(v)),
                slot_error: f.get(2).and_then(|v| value(v)),
                containment_error: f.get(3).and_then(|v| value(v)),
            })
        })
        .collect()
}

/// A number as `trials.csv` writes it: empty when there is none.
fn cell(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// A label as a CSV field: quoted if it holds a comma or a quote.
fn field(label: &str) -> String {
    if label.contains([',', '"']) {
        format!("\"{}\"", label.replace('"', "\"\""))
    } else {
        label.to_string()
    }
}

/// `trials.csv`: one row per trial, in variant and trial order.
pub fn trials_csv(results: &[TrialResult]) -> String {
    let mut out = trial_columns().join(",") + "\n";
    for r in results {
        let label = |a: usize| r.labels.get(a).map_or(String::new(), |l| field(l));
        let mut row = vec![label(0), label(1), r.trial.to_string(), r.seed.to_string()];
        row.extend(
            SCALAR_METRICS
                .iter()
                .map(|&m| cell(r.metrics.get(m).copied().flatten())),
        );
        row.extend([
            r.nash_stable.map_or(String::new(), |b| b.to_string()),
            format!("{:.3}", r.wall_s),
            field(&r.status),
            r.variant.to_string(),
        ]);
        out += &(row.join(",") + "\n");
    }
    out
}

/// `curves.csv`: every trial's curve.
pub fn curves_csv(results: &[TrialResult]) -> String {
    let mut out = CURVE_HEADER.to_string() + "\n";
    for r in results {
        let label = |a: usize| r.labels.get(a).map_or(String::new(), |l| field(l));
        for p in &r.curve {
            let _ = writeln!(
                out,
                "{},{},{},{:.2},{},{},{}",
                label(0),
                label(1),
                r.trial,
                p.t,
                cell(p.formation_error),
                cell(p.slot_error),
                cell(p.containment_error),
            );
        }
    }
    out
}

/// Median, quartiles and range of some values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// How many values there were.
    pub count: usize,
    /// The smallest.
    pub min: f64,
    /// The first quartile.
    pub q1: f64,
    /// The median.
    pub median: f64,
    /// The third quartile.
    pub q3: f64,
    /// The largest.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (linear interpolation between order statistics), if any.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Spread> {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| {
            let pos = q * (v.len() - 1) as f64;
            let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
            v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
        };
        Some(Spread {
            count: v.len(),
            min: v[0],
            q1: at(0.25),
            median: at(0.5),
            q3: at(0.75),
            max: v[v.len() - 1],
        })
    }
}

/// One variant's outcome in `experiment.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VariantSummary {
    /// Its labels, one per axis.
    pub labels: Vec<String>,
    /// Trials that ran to their end.
    pub ok: usize,
    /// Trials that failed.
    pub failed: usize,
    /// Trials whose metric has no value (e.g. no settling time) among the ok ones, per metric.
    pub missing: BTreeMap<String, usize>,
    /// Every scalar metric's spread over the ok trials that have it.
    pub stats: BTreeMap<String, Spread>,
}

/// Each variant's summary, for `variants` variants of `labels`.
pub fn summarize(results: &[TrialResult], labels: &[Vec<String>]) -> Vec<VariantSummary> {
    labels
        .iter()
        .enumerate()
        .map(|(v, labels)| {
            let mine: Vec<&TrialResult> = results.iter().filter(|r| r.variant == v).collect();
            let ok: Vec<&&TrialResult> = mine.iter().filter(|r| r.ok()).collect();
            let mut stats = BTreeMap::new();
            let mut missing = BTreeMap::new();
            for m in SCALAR_METRICS {
                let values: Vec<f64> = ok
                    .iter()
                    .filter_map(|r| r.metrics.get(m).copied().flatten())
                    .collect();
                missing.insert(m.to_string(), ok.len() - values.len());
                if let Some(s) = Spread::of(values) {
                    stats.insert(m.to_string(), s);
                }
            }
            VariantSummary {
                labels: labels.clone(),
                ok: ok.len(),
                failed: mine.len() - ok.len(),
                missing,
                stats,
            }
        })
        .collect()
}

/// A curve metric's value in a curve point.
pub fn curve_value(metric: &str, p: &CurvePoint) -> Option<f64> {
    match metric {
        "formation_error" => p.formation_error,
        "slot_error" => p.slot_error,
        "containment_error" => p.containment_error,
        _ => None,
    }
}

/// Per time of the curves of `results` (ok trials of one variant): (t, min, median, max) of
/// `metric` over the trials that have a value then.
pub fn band(results: &[&TrialResult], metric: &str) -> Vec<(f64, f64, f64, f64)> {
    debug_assert!(CURVE_METRICS.contains(&metric));
    let longest = results.iter().map(|r| r.curve.len()).max().unwrap_or(0);
    (0..longest)
        .filter_map(|i| {
            let t = results.iter().find_map(|r| r.curve.get(i))?.t;
            let values = results
                .iter()
                .filter_map(|r| curve_value(metric, r.curve.get(i)?));
            let s = Spread::of(values)?;
            Some((t, s.min, s.median, s.max))
        })
        .collect()
}

/// `line` split into its comma-separated fields, a field in double quotes holding commas and
/// doubled quotes.
fn split_csv(line: &str) -> Vec<String> {
    let mut fields = vec![String::new()];
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                chars.next();
                fields.last_mut().expect("never empty").push('"');
            }
            ('"', _) => quoted = !quoted,
            (',', false) => fields.push(String::new()),
            (c, _) => fields.last_mut().expect("never empty").push(c),
        }
    }
    fields
}

/// Reads the trials of a sweep back from its `trials.csv` and `curves.csv` in `dir` (what
/// `corral plot` draws from).
pub fn read_csvs(dir: &Path) -> Result<Vec<TrialResult>> {
    let path = dir.join("trials.csv");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    let columns = trial_columns().join(",");
    anyhow::ensure!(
        header == columns,
        "{}, line 1: expected the header {columns}",
        path.display(),
    );
    let tail = LEADING_COLUMNS.len() + SCALAR_METRICS.len();
    let number = |f: &str| f.parse::<f64>().ok();
    let mut results = Vec::new();
    for (i, line) in lines.enumerate() {
        let f = split_csv(line);
        let at = || format!("{}, line {}", path.display(), i + 2);
        anyhow::ensure!(
            f.len() == tail + TRAILING_COLUMNS.len(),
            "{}: expected {} fields",
            at(),
            tail + TRAILING_COLUMNS.len()
        );
        let labels: Vec<String> = f[..2].iter().filter(|l| !l.is_empty()).cloned().collect();
        let parse = |k: usize| f[k].parse::<u64>().with_context(at);
        let metrics = (SCALAR_METRICS.iter().enumerate())
            .map(|(k, &m)| (m.to_string(), number(&f[LEADING_COLUMNS.len() + k])))
            .collect();
        results.push(TrialResult {
            variant: parse(tail + 3)? as usize,
            labels,
            trial: parse(2)? as u32,
            seed: parse(3)?,
            status: f[tail + 2].clone(),
            wall_s: number(&f[tail + 1]).unwrap_or(0.0),
            metrics,
            nash_stable: f[tail].parse().ok(),
            curve: Vec::new(),
        });
    }
    let path = dir.join("curves.csv");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    for (i, line) in text.lines().enumerate().skip(1) {
        let f = split_csv(line);
        anyhow::ensure!(
            f.len() == 7,
            "{}, line {}: expected 7 fields",
            path.display(),
            i + 1
        );
        let labels: Vec<String> = f[..2].iter().filter(|l| !l.is_empty()).cloned().collect();
        let trial: u32 = f[2]
            .parse()
            .with_context(|| format!("{}, line {}", path.display(), i + 1))?;
        let t = number(&f[3])
            .with_context(|| format!("{}, line {}: no time", path.display(), i + 1))?;
        if let Some(r) = results
            .iter_mut()
            .find(|r| r.labels == labels && r.trial == trial)
        {
            r.curve.push(CurvePoint {
                t,
                formation_error: number(&f[4]),
                slot_error: number(&f[5]),
                containment_error: number(&f[6]),
            });
        }
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_keep_quoted_commas() {
        assert_eq!(
            split_csv("a,\"b, c\",,\"d\"\"e\""),
            ["a", "b, c", "", "d\"e"]
        );
    }

    #[test]
    fn spread_interpolates_quartiles_and_skips_non_finite_values() {
        let s = Spread::of([4.0, 1.0, 3.0, 2.0, f64::NAN]).unwrap();
        assert_eq!((s.count, s.min, s.median, s.max), (4, 1.0, 2.5, 4.0));
        assert_eq!((s.q1, s.q3), (1.75, 3.25));
        assert!(Spread::of([]).is_none());
    }

    #[test]
    fn rows_leave_missing_values_empty_and_quote_labels() {
        let mut r = TrialResult::failed(0, vec!["a, b".into()], (3, 7), "timeout".into(), 1.5);
        r.metrics.insert("collisions".into(), Some(0.0));
        let csv = trials_csv(&[r]);
        let row = csv.lines().nth(1).unwrap();
        assert!(row.starts_with("\"a, b\",,3,7,,"), "{row}");
        assert!(row.ends_with(",1.500,timeout,0"), "{row}");
        assert_eq!(
            csv.lines().next().unwrap().split(',').count(),
            trial_columns().len()
        );
    }
}
