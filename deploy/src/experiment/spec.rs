//! Experiment files: a base scenario, fields set on it, one or two axes of values, the number
//! of trials and the metric the figure shows. Resolved into the variants of the sweep, each a
//! scenario checked like any other before the first trial starts.
//!
//! ```toml
//! description = "Fig. 8: the formation error against the communication delay"
//! base = "rescue10"          # a built-in scenario, or a path relative to this file
//! trials = 50
//! metric = "formation_error" # a curve over time, or a column of trials.csv
//! claim = "decays within 15 s up to 2 s of delay" # what the paper says, under the table
//! [set]                      # applied to every variant
//! "run.duration_s" = 50.0
//! [[axis]]
//! name = "delay (s)"
//! field = "net.link.delay_s"
//! values = [0.0, 1.0, 2.0, 3.0]
//! [[axis]]                   # a second axis makes a grid; whole variants where a value is
//! name = "graph"             # more than one field
//! variants = [
//!   { label = "ring", set = { "net.graph" = { kind = "ring" } } },
//!   { label = "complete", set = { "net.graph" = { kind = "complete" } } },
//! ]
//! [claims]                   # what it says at a value of the first axis, beside its rows
//! "0.0" = "to zero within 15 s"
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use super::edit;
use crate::input_error::InputError;
use crate::scenario::{self, Scenario};

/// Metrics drawn as a curve over time (Fig. 8): from each trial's `errors.csv`.
pub const CURVE_METRICS: [&str; 3] = ["formation_error", "slot_error", "containment_error"];

/// Metrics drawn as box plots over the values (Fig. 10): the numeric columns of `trials.csv`.
pub const SCALAR_METRICS: [&str; 11] = [
    "settling_time_s",
    "formation_error_final",
    "formation_error_max",
    "slot_error_final",
    "containment_error_final",
    "followers_inside_hull",
    "collisions",
    "min_robot_distance",
    "grape_rounds",
    "leader_saturated_share",
    "leader_reversals_per_s",
];

/// An experiment file as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentFile {
    /// One line saying what the experiment measures.
    #[serde(default)]
    pub description: String,
    /// The scenario every variant starts from: a built-in name or a path relative to the file.
    pub base: String,
    /// Trials per variant, each with its own seed (the same seeds for every variant).
    pub trials: u32,
    /// What the figure shows: one of [`CURVE_METRICS`] or [`SCALAR_METRICS`].
    pub metric: String,
    /// Fields set on the base scenario for every variant, by dotted path.
    #[serde(default)]
    pub set: toml::Table,
    /// One or two axes.
    pub axis: Vec<AxisFile>,
    /// What the paper (or whoever the experiment checks) says of the whole sweep.
    #[serde(default)]
    pub claim: String,
    /// What it says at a value of the first axis, keyed by the value's label.
    #[serde(default)]
    pub claims: BTreeMap<String, String>,
}

/// One `[[axis]]` as written: a field and its values, or a list of whole variants.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisFile {
    /// How the axis is labelled (with its unit).
    pub name: String,
    /// The field the values go to, by dotted path.
    pub field: Option<String>,
    /// The values of `field`.
    #[serde(default)]
    pub values: Vec<toml::Value>,
    /// Whole variants, each a label and the fields it sets.
    #[serde(default)]
    pub variants: Vec<VariantFile>,
}

/// One variant of an axis as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariantFile {
    /// Its label on the axis.
    pub label: String,
    /// The fields it sets, by dotted path.
    pub set: toml::Table,
}

/// A point of an axis: its label and the fields it sets.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisPoint {
    /// How the value is written in trials.csv and on the figure.
    pub label: String,
    /// (dotted path, value) pairs.
    pub edits: Vec<(String, toml::Value)>,
}

/// An axis, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Its name.
    pub name: String,
    /// Its points, in order.
    pub points: Vec<AxisPoint>,
}

/// One variant of the sweep: a point of each axis and the scenario they make.
#[derive(Clone, Debug)]
pub struct Variant {
    /// The index of its point on each axis.
    pub at: Vec<usize>,
    /// Its labels, one per axis.
    pub labels: Vec<String>,
    /// The scenario, as TOML (what a trial runs).
    pub toml: String,
    /// The scenario, checked.
    pub scenario: Scenario,
}

/// An experiment ready to run.
#[derive(Clone, Debug)]
pub struct Experiment {
    /// Its name (the built-in's, or the file's stem).
    pub name: String,
    /// What it measures.
    pub description: String,
    /// The base scenario as written.
    pub base: String,
    /// Trials per variant.
    pub trials: u32,
    /// The figure's metric.
    pub metric: String,
    /// The axes.
    pub axes: Vec<Axis>,
    /// Every variant, the first axis varying slowest.
    pub variants: Vec<Variant>,
    /// What the paper says of the whole sweep (may be empty).
    pub claim: String,
    /// What the paper says at a value of the first axis, by its label.
    pub claims: BTreeMap<String, String>,
}

impl Experiment {
    /// Whether the metric is a curve over time.
    pub fn curve(&self) -> bool {
        CURVE_METRICS.contains(&self.metric.as_str())
    }
}

fn invalid(file: &str, field: impl Into<String>, message: impl Into<String>) -> InputError {
    InputError::Invalid {
        file: file.into(),
        field: field.into(),
        message: message.into(),
    }
}

/// How a value of an axis is written: TOML's own form, strings without quotes.
fn label_of(value: &toml::Value) -> String {
    match value {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Flattens a `set` table into (dotted path, value) pairs: its keys are paths.
fn edits_of(set: &toml::Table) -> Vec<(String, toml::Value)> {
    set.iter().map(|(k, v)| (k.clone(), v.clone())).collect()
}

impl AxisFile {
    fn resolve(&self, file: &str, field: &str) -> Result<Axis, InputError> {
        let points: Vec<AxisPoint> = match (
            &self.field,
            self.values.is_empty(),
            self.variants.is_empty(),
        ) {
            (Some(path), false, true) => self
                .values
                .iter()
                .map(|v| AxisPoint {
                    label: label_of(v),
                    edits: vec![(path.clone(), v.clone())],
                })
                .collect(),
            (None, true, false) => self
                .variants
                .iter()
                .map(|v| AxisPoint {
                    label: v.label.clone(),
                    edits: edits_of(&v.set),
                })
                .collect(),
            (Some(_), true, _) => {
                return Err(invalid(
                    file,
                    format!("{field}.values"),
                    "expected at least one value",
                ));
            }
            (None, true, true) => {
                return Err(invalid(
                    file,
                    field,
                    "expected either field and values, or variants",
                ));
            }
            _ => {
                return Err(invalid(
                    file,
                    field,
                    "expected either field and values, or variants, not both",
                ));
            }
        };
        let mut labels: Vec<&str> = points.iter().map(|p| p.label.as_str()).collect();
        labels.sort_unstable();
        if let Some(w) = labels.windows(2).find(|w| w[0] == w[1]) {
            return Err(invalid(
                file,
                field,
                format!("the label {:?} is used twice", w[0]),
            ));
        }
        Ok(Axis {
            name: self.name.clone(),
            points,
        })
    }
}

/// Reads an experiment from its text; `file` names it in errors, `dir` is where a base
/// scenario's path is relative to. Every variant is built and checked, with each trial's seed
/// from `first_seed` on.
pub fn resolve(
    name: &str,
    text: &str,
    (file, dir): (&str, &Path),
    trials: Option<u32>,
    first_seed: u64,
) -> Result<Experiment, InputError> {
    let spec: ExperimentFile = toml::from_str(text).map_err(|e| InputError::Parse {
        file: file.into(),
        message: e.to_string(),
    })?;
    let trials = trials.unwrap_or(spec.trials);
    if trials == 0 {
        return Err(invalid(file, "trials", "expected at least one trial"));
    }
    let metric = spec.metric.as_str();
    if !CURVE_METRICS.contains(&metric) && !SCALAR_METRICS.contains(&metric) {
        let known = [&CURVE_METRICS[..], &SCALAR_METRICS[..]]
            .concat()
            .join(", ");
        return Err(invalid(
            file,
            "metric",
            format!("expected one of {known}, got {metric:?}"),
        ));
    }
    if !(1..=2).contains(&spec.axis.len()) {
        return Err(invalid(
            file,
            "axis",
            format!(
                "expected one or two [[axis]] entries, got {}",
                spec.axis.len()
            ),
        ));
    }
    let axes: Vec<Axis> = (spec.axis.iter().enumerate())
        .map(|(i, a)| a.resolve(file, &format!("axis[{i}]")))
        .collect::<Result<_, _>>()?;
    if let Some(label) =
        (spec.claims.keys()).find(|k| !axes[0].points.iter().any(|p| &p.label == *k))
    {
        return Err(invalid(
            file,
            format!("claims.{label}"),
            format!("no value of the first axis is labelled {label:?}"),
        ));
    }
    let (base, base_label) = scenario::base_text(&spec.base, dir, file)?;
    let base: toml::Table = base
        .parse()
        .map_err(|e: toml::de::Error| InputError::Parse {
            file: base_label.clone(),
            message: e.to_string(),
        })?;
    let mut grid: Vec<Vec<usize>> = vec![vec![]];
    for axis in &axes {
        grid = grid
            .into_iter()
            .flat_map(|at| (0..axis.points.len()).map(move |i| [at.clone(), vec![i]].concat()))
            .collect();
    }
    let mut variants = Vec::with_capacity(grid.len());
    for at in grid {
        let mut doc = base.clone();
        let mut apply = |edits: &[(String, toml::Value)], place: String| {
            edits.iter().try_for_each(|(path, value)| {
                edit::set(&mut doc, path, value.clone())
                    .map_err(|e| invalid(file, format!("{place}: {path}"), e))
            })
        };
        apply(&edits_of(&spec.set), "set".into())?;
        for (a, &i) in at.iter().enumerate() {
            let point = &axes[a].points[i];
            apply(&point.edits, format!("axis[{a}] {:?}", point.label))?;
        }
        let labels: Vec<String> = (at.iter().enumerate())
            .map(|(a, &i)| axes[a].points[i].label.clone())
            .collect();
        let place = format!("{file}: the variant {}", labels.join(" / "));
        let toml = toml::to_string(&doc).map_err(|e| invalid(file, "set", e.to_string()))?;
        let scenario = scenario::parse(&toml, &place)?;
        for trial in 0..trials {
            scenario.check_layout(&place, first_seed + trial as u64)?;
        }
        variants.push(Variant {
            at,
            labels,
            toml,
            scenario,
        });
    }
    Ok(Experiment {
        name: name.to_string(),
        description: spec.description,
        base: spec.base,
        trials,
        metric: spec.metric,
        axes,
        variants,
        claim: spec.claim,
        claims: spec.claims,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = r#"
base = "formation"
trials = 2
metric = "settling_time_s"
[set]
"run.duration_s" = 5.0
"agent.heartbeat_timeout_s" = 5.0
[[axis]]
name = "delay (s)"
field = "net.link.delay_s"
values = [0.0, 0.5]
"#;

    fn resolve_text(text: &str) -> Result<Experiment, InputError> {
        resolve("small", text, ("small.toml", Path::new(".")), None, 1)
    }

    fn error(text: &str) -> String {
        resolve_text(text).unwrap_err().to_string()
    }

    #[test]
    fn a_field_axis_makes_one_variant_per_value() {
        let e = resolve_text(SMALL).unwrap();
        assert_eq!(e.variants.len(), 2);
        assert_eq!(e.variants[1].labels, ["0.5"]);
        assert_eq!(e.variants[1].scenario.net.link.delay_s, 0.5);
        assert_eq!(e.variants[0].scenario.run.duration_s, 5.0);
        assert!(!e.curve());
    }

    #[test]
    fn a_second_axis_makes_a_grid_with_the_first_varying_slowest() {
        let text = format!(
            "{SMALL}[[axis]]\nname = \"graph\"\nvariants = [\n\
             {{ label = \"ring\", set = {{ \"net.graph\" = {{ kind = \"ring\" }} }} }},\n\
             {{ label = \"complete\", set = {{ \"net.graph\" = {{ kind = \"complete\" }} }} }}]\n"
        );
        let e = resolve_text(&text).unwrap();
        let labels: Vec<Vec<String>> = e.variants.iter().map(|v| v.labels.clone()).collect();
        assert_eq!(
            labels,
            [
                ["0.0", "ring"],
                ["0.0", "complete"],
                ["0.5", "ring"],
                ["0.5", "complete"]
            ]
        );
    }

    #[test]
    fn bad_experiments_are_refused_naming_the_place() {
        let cases = [
            (SMALL.replace("trials = 2", "trials = 0"), "trials"),
            (SMALL.replace("[0.0, 0.5]", "[]"), "axis[0].values"),
            (SMALL.replace("net.link.delay_s", "net.link.delay"), "delay"),
            (
                SMALL.replace("net.link.delay_s", "net.bogus.delay_s"),
                "bogus",
            ),
            (
                SMALL.replace("[0.0, 0.5]", "[0.0, \"half\"]"),
                "the variant half",
            ),
            (SMALL.replace("settling_time_s", "happiness"), "metric"),
            (
                SMALL.replace("base = \"formation\"", "base = \"nowhere.toml\""),
                "base",
            ),
            (format!("{SMALL}extra = 1\n"), "extra"),
            (SMALL.replace("[0.0, 0.5]", "[-1.0, 0.5]"), "net.link"),
            (SMALL.replace("[0.0, 0.5]", "[0.5, 0.5]"), "used twice"),
            (
                format!("{SMALL}[claims]\n\"0.7\" = \"fast\"\n"),
                "claims.0.7",
            ),
        ];
        for (text, named) in cases {
            let err = error(&text);
            assert!(err.contains(named), "{named:?} not in: {err}");
            assert!(err.contains("small.toml"), "the file is not named: {err}");
        }
        let no_axis = SMALL.split("[[axis]]").next().unwrap().to_string();
        assert!(error(&no_axis).contains("axis"));
    }
}
