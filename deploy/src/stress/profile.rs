//! Stress profiles: a scenario and the disturbances `corral stress` adds to it per seed.
//!
//! ```toml
//! description = "30 % of the leaders killed at random times, half restarted, one join"
//! base = "clusters"      # a built-in scenario, or a path relative to this file
//! settle_s = 40.0        # the run goes on this long after the last disturbance
//! robots = 20            # leaders and followers (spawned groups resized); --robots overrides
//! rogue = false          # a stranger inside the run floods every robot with bad packets
//! run_timeout_s = 900    # a run still going after this long fails; --run-timeout-s overrides
//!
//! [set]                  # fields of the base, by dotted path (as in experiment files)
//! "net.link.loss" = { kind = "bernoulli", p = 0.2 }
//!
//! [split]                # the two halves of the arena (by start position) lose each other
//! t = 10.0
//! until = 20.0           # left out: the split never heals (and the profile cannot recover)
//!
//! [churn]                # drawn from the seed
//! kill_share = 0.3       # of the starting leaders, SIGKILLed at uniform times in [from_s, until_s)
//! restart_share = 0.5    # of the killed ones, restarted between their kill and until_s
//! joins = 1              # new leaders at uniform times in [from_s, until_s), at clear places
//! from_s = 5.0
//! until_s = 25.0
//! ```
//!
//! A plain scenario file is a profile too: its own faults, joins, restarts, partitions and
//! graph switches are the disturbances, and its duration stays as written.

use std::path::Path;

use serde::Deserialize;

use crate::catalog::{self, BuiltIn};
use crate::input_error::InputError;

/// The profiles that ship with corral: (name, one-line description, TOML).
pub const BUILT_IN: &[BuiltIn] = &[
    (
        "partition",
        "the two halves of the arena lose each other for 10 s, then heal",
        include_str!("../../stress/partition.toml"),
    ),
    (
        "bursty",
        "Gilbert-Elliott loss, 50 % on average, in bursts of about 10 packets",
        include_str!("../../stress/bursty.toml"),
    ),
    (
        "flapping",
        "the leaders' graph switches every 0.5 s among random connected graphs for 30 s",
        include_str!("../../stress/flapping.toml"),
    ),
    (
        "churn",
        "30 % of the leaders SIGKILLed at random times, half of them restarted, one join",
        include_str!("../../stress/churn.toml"),
    ),
    (
        "radio",
        "loss rising with distance (50 % at 14 m) and one leader with a bad radio",
        include_str!("../../stress/radio.toml"),
    ),
    (
        "rogue",
        "a stranger inside the run floods every robot with malformed packets",
        include_str!("../../stress/rogue.toml"),
    ),
    (
        "crowd",
        "500 robots around 10 targets through processes, 20 % loss",
        include_str!("../../stress/crowd.toml"),
    ),
    (
        "everything",
        "partition, bursts, flapping and churn at once",
        include_str!("../../stress/everything.toml"),
    ),
];

/// A profile file as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileFile {
    #[serde(default)]
    description: String,
    base: String,
    settle_s: f64,
    #[serde(default)]
    robots: Option<usize>,
    #[serde(default)]
    rogue: bool,
    #[serde(default)]
    run_timeout_s: Option<u64>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    split: Option<Split>,
    #[serde(default)]
    churn: Option<Churn>,
}

/// `[split]`: every robot on one side of the arena's vertical midline (by where it starts, or
/// joins) loses every link to the other side over [t, until).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Split {
    /// When the split starts (s).
    pub t: f64,
    /// When it heals (s); never, if left out.
    #[serde(default)]
    pub until: Option<f64>,
}

/// `[churn]`: leaders killed, restarted and joining at times drawn from the seed.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Churn {
    /// Share of the starting leaders SIGKILLed, in [0, 1].
    pub kill_share: f64,
    /// Share of the killed ones restarted, in [0, 1].
    pub restart_share: f64,
    /// New leaders joining.
    #[serde(default)]
    pub joins: usize,
    /// Start of the churn window (s).
    pub from_s: f64,
    /// End of the churn window (s).
    pub until_s: f64,
}

/// A profile, read and checked: the base scenario with its fields set, and what to add.
#[derive(Clone, Debug)]
pub struct Profile {
    /// Its name.
    pub name: String,
    /// What it does.
    pub description: String,
    /// How errors name it.
    pub file: String,
    /// The scenario the disturbances are added to (TOML).
    pub base: toml::Table,
    /// How long the run goes on after the last disturbance (s); `None` for a plain scenario,
    /// whose duration stays as written.
    pub settle_s: Option<f64>,
    /// Leaders and followers, if the team is resized.
    pub robots: Option<usize>,
    /// Whether a stranger floods the robots.
    pub rogue: bool,
    /// How long one of its runs may take (s), if not the command's default.
    pub run_timeout_s: Option<u64>,
    /// The split, if any.
    pub split: Option<Split>,
    /// The churn, if any.
    pub churn: Option<Churn>,
}

fn invalid(file: &str, field: &str, message: impl Into<String>) -> InputError {
    InputError::Invalid {
        file: file.into(),
        field: field.into(),
        message: message.into(),
    }
}

/// Reads a profile: a built-in's name, a profile file (one with a `base`) or a scenario file.
pub fn load(spec: &str) -> Result<Profile, InputError> {
    let source = catalog::read(BUILT_IN, spec, "stress profile")?;
    let file = (source.label.as_str(), source.dir.as_path());
    parse(&source.name, &source.text, file)
}

/// Reads a profile or a plain scenario from `text`; `file` names it in errors, a base path is
/// relative to `dir`.
fn parse(name: &str, text: &str, (file, dir): (&str, &Path)) -> Result<Profile, InputError> {
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| InputError::Parse {
            file: file.into(),
            message: e.to_string(),
        })?;
    if !table.contains_key("base") {
        // A plain scenario: checked as one.
        crate::scenario::parse(text, file)?;
        return Ok(Profile {
            name: name.into(),
            description: String::new(),
            file: file.into(),
            base: table,
            settle_s: None,
            robots: None,
            rogue: false,
            run_timeout_s: None,
            split: None,
            churn: None,
        });
    }
    let spec: ProfileFile = toml::from_str(text).map_err(|e| InputError::Parse {
        file: file.into(),
        message: e.to_string(),
    })?;
    if !(spec.settle_s.is_finite() && spec.settle_s > 0.0) {
        return Err(invalid(
            file,
            "settle_s",
            format!("expected a time > 0 (s), got {}", spec.settle_s),
        ));
    }
    if spec.run_timeout_s == Some(0) {
        return Err(invalid(
            file,
            "run_timeout_s",
            "expected a time >= 1 (s), got 0",
        ));
    }
    if let Some(split) = &spec.split {
        split.check(file)?;
    }
    if let Some(churn) = &spec.churn {
        churn.check(file)?;
    }
    let (base_text, base_label) = crate::scenario::base_text(&spec.base, dir, file)?;
    let mut base: toml::Table =
        base_text
            .parse()
            .map_err(|e: toml::de::Error| InputError::Parse {
                file: base_label,
                message: e.to_string(),
            })?;
    for (path, value) in &spec.set {
        crate::experiment::set_field(&mut base, path, value.clone())
            .map_err(|e| invalid(file, &format!("set: {path}"), e))?;
    }
    Ok(Profile {
        name: name.into(),
        description: spec.description,
        file: file.into(),
        base,
        settle_s: Some(spec.settle_s),
        robots: spec.robots,
        rogue: spec.rogue,
        run_timeout_s: spec.run_timeout_s,
        split: spec.split,
        churn: spec.churn,
    })
}

impl Split {
    fn check(&self, file: &str) -> Result<(), InputError> {
        if !(self.t.is_finite() && self.t >= 0.0) {
            return Err(invalid(
                file,
                "split.t",
                format!("expected a time >= 0 (s), got {}", self.t),
            ));
        }
        if let Some(until) = self.until.filter(|u| !(u.is_finite() && *u > self.t)) {
            return Err(invalid(
                file,
                "split.until",
                format!("expected a time after split.t = {} s, got {until}", self.t),
            ));
        }
        Ok(())
    }
}

impl Churn {
    fn check(&self, file: &str) -> Result<(), InputError> {
        for (field, share) in [
            ("churn.kill_share", self.kill_share),
            ("churn.restart_share", self.restart_share),
        ] {
            if !(0.0..=1.0).contains(&share) {
                return Err(invalid(
                    file,
                    field,
                    format!("expected a share in [0, 1], got {share}"),
                ));
            }
        }
        if !(self.from_s.is_finite() && self.from_s >= 0.0) {
            return Err(invalid(
                file,
                "churn.from_s",
                format!("expected a time >= 0 (s), got {}", self.from_s),
            ));
        }
        if !(self.until_s.is_finite() && self.until_s > self.from_s) {
            return Err(invalid(
                file,
                "churn.until_s",
                format!(
                    "expected a time after churn.from_s = {} s, got {}",
                    self.from_s, self.until_s
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_built_in_profile_reads() {
        for (name, _, _) in BUILT_IN {
            let p = load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(p.settle_s.is_some(), "{name}");
        }
    }

    #[test]
    fn bad_profiles_are_refused_naming_the_field() {
        let good = "base = \"clusters\"\nsettle_s = 10.0\n";
        for (text, field) in [
            ("base = \"clusters\"\nsettle_s = 0.0\n", "settle_s"),
            (
                &format!("{good}[split]\nt = 5.0\nuntil = 4.0\n"),
                "split.until",
            ),
            (&format!("{good}[split]\nt = -1.0\n"), "split.t"),
            (
                &format!(
                    "{good}[churn]\nkill_share = 1.5\nrestart_share = 0.5\nfrom_s = 1.0\nuntil_s = 2.0\n"
                ),
                "churn.kill_share",
            ),
            (
                &format!(
                    "{good}[churn]\nkill_share = 0.5\nrestart_share = 0.5\nfrom_s = 3.0\nuntil_s = 2.0\n"
                ),
                "churn.until_s",
            ),
            (&format!("{good}run_timeout_s = 0\n"), "run_timeout_s"),
            (&format!("{good}run_timeout_s = -5\n"), "run_timeout_s"),
            (&format!("{good}bogus = 1\n"), "bogus"),
            (&format!("{good}[set]\n\"run.nope\" = 1\n"), ""),
            ("base = \"nowhere.toml\"\nsettle_s = 10.0\n", "base"),
        ] {
            let err = parse("p", text, ("p.toml", Path::new("."))).map_or_else(
                |e| e.to_string(),
                |p| {
                    // A field the base has no such section for is found once the scenario is
                    // read: `set` only edits the document.
                    crate::scenario::parse(&toml::to_string(&p.base).unwrap(), "p.toml")
                        .err()
                        .map_or_else(|| "accepted".into(), |e| e.to_string())
                },
            );
            assert!(
                err.contains("p.toml") && err.contains(field) && err != "accepted",
                "{text}: {err}"
            );
        }
    }
}
