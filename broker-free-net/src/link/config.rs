//! The link model's configuration, read from a scenario's `[net.link]`, and its validation.

use serde::{Deserialize, Serialize};

/// Delay, jitter, loss, duplicates and capacity of every directed link, and the overrides that
/// give some links other values, e.g.
///
/// ```toml
/// [net.link]
/// delay_s = 0.05
/// jitter = { kind = "uniform", half_width_s = 0.01 }
/// loss = { kind = "range", d50_m = 8.0, width_m = 1.0 }
/// duplicate_p = 0.01
/// capacity_per_tick = 2
///
/// [[net.link.overrides]]
/// robots = [4]
/// loss = { kind = "bernoulli", p = 0.5 }
///
/// [net.link.grape]
/// delay_s = 0.0
/// ```
///
/// Every field has a default (no delay beyond the one-tick minimum, no jitter, no loss, no
/// duplicates, no capacity limit, no overrides, GRAPE's messages with the states).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LinkConfig {
    /// Constant part of the delay (s), finite and >= 0.
    pub delay_s: f64,
    /// Random part of the delay, drawn per packet.
    pub jitter: Jitter,
    /// Packet loss process.
    pub loss: Loss,
    /// Probability in [0, 1] that a packet the loss process let through arrives a second time,
    /// the copy with a delay of its own, never before the original.
    pub duplicate_p: f64,
    /// At most this many packets (copies included) of one directed link are delivered at one
    /// tick, an integer >= 1; the rest are dropped as congested. Left out: unlimited.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub capacity_per_tick: Option<u32>,
    /// `[[net.link.overrides]]`: other values for some links, applied in order, field by field.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<LinkOverride>,
    /// `[net.link.grape]`: GRAPE's messages on links of their own, with other values than the
    /// states'. Left out: a leader's GRAPE message travels with its state, one packet, one fate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grape: Option<GrapeLinkConfig>,
}

/// `[net.link.grape]`: the values of the links GRAPE's messages travel on, apart from the
/// states, e.g. the states delayed and the clustering not:
///
/// ```toml
/// [net.link]
/// delay_s = 1.0
///
/// [net.link.grape]
/// delay_s = 0.0
///
/// [[net.link.grape.overrides]]
/// robots = [4]
/// loss = { kind = "bernoulli", p = 0.5 }
/// ```
///
/// GRAPE's message on the link from → to gets, in this order: the state link's values for that
/// link (`[net.link]` with every `[[net.link.overrides]]` entry that selects it), then the fields
/// given here, then every `[[net.link.grape.overrides]]` entry that selects the link, field by
/// field ([`LinkConfig::resolve_for`] with [`LinkKind::Grape`]). So an override of the state
/// links applies to both kinds, and this table changes only what it names. Like an override, it
/// can set a capacity but not lift one.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrapeLinkConfig {
    /// GRAPE's constant delay (s) on every link; see [`LinkConfig::delay_s`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_s: Option<f64>,
    /// GRAPE's jitter on every link; see [`LinkConfig::jitter`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter: Option<Jitter>,
    /// GRAPE's loss process on every link; see [`LinkConfig::loss`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<Loss>,
    /// GRAPE's duplicate probability on every link; see [`LinkConfig::duplicate_p`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicate_p: Option<f64>,
    /// GRAPE's capacity on every link; see [`LinkConfig::capacity_per_tick`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capacity_per_tick: Option<u32>,
    /// `[[net.link.grape.overrides]]`: other values for GRAPE's messages on some links, applied
    /// in order after the fields above, as `[[net.link.overrides]]` are to the states'.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<LinkOverride>,
}

/// What a link model carries: which of a robot's messages, and so which values and draws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LinkKind {
    /// The robots' packets: the states, with GRAPE's messages unless `[net.link.grape]` is
    /// given. Values: `[net.link]` with `[[net.link.overrides]]`; draws keyed by the purpose
    /// alone.
    #[default]
    Packet,
    /// GRAPE's messages on links of their own (`[net.link.grape]`). Values: the state link's,
    /// then `[net.link.grape]`'s fields, then `[[net.link.grape.overrides]]`; draws keyed by the
    /// purpose plus [`GRAPE_PURPOSE_OFFSET`], so independent of the states'.
    Grape,
}

/// Added to the purpose key of every draw a [`LinkKind::Grape`] model makes
/// ([`crate::seeded::Purpose::key`]), so that GRAPE's losses, delays and duplicates are drawn
/// apart from those of the states on the same link and tick. Larger than every purpose.
pub const GRAPE_PURPOSE_OFFSET: u64 = 1_000;

impl LinkKind {
    /// What this kind adds to the purpose key of each of its draws: 0 for
    /// [`LinkKind::Packet`] (so its draws are those of a model with no kinds), and
    /// [`GRAPE_PURPOSE_OFFSET`] for [`LinkKind::Grape`].
    pub const fn purpose_offset(self) -> u64 {
        match self {
            LinkKind::Packet => 0,
            LinkKind::Grape => GRAPE_PURPOSE_OFFSET,
        }
    }
}

/// One `[[net.link.overrides]]` entry: the links it selects and the fields it sets on them.
///
/// Links are selected by `from` and/or `to` (the directed links from robot `from` to robot `to`;
/// one of them left out means any robot on that side), or by `robots` (every link to or from
/// any of those robots). A field left out keeps the value `[net.link]` (or an earlier override
/// that selects the link) gave it; a later entry wins over an earlier one field by field.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkOverride {
    /// The sending robot of the selected links.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from: Option<u32>,
    /// The receiving robot of the selected links.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<u32>,
    /// Robots every link to or from which is selected (not together with `from` or `to`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robots: Option<Vec<u32>>,
    /// See [`LinkConfig::delay_s`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_s: Option<f64>,
    /// See [`LinkConfig::jitter`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter: Option<Jitter>,
    /// See [`LinkConfig::loss`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<Loss>,
    /// See [`LinkConfig::duplicate_p`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicate_p: Option<f64>,
    /// See [`LinkConfig::capacity_per_tick`]. An override can set a capacity, not lift one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capacity_per_tick: Option<u32>,
}

/// What one directed link does to its packets: `[net.link]`'s values with every override that
/// selects the link applied ([`LinkConfig::resolve`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkParams {
    /// Constant part of the delay (s).
    pub delay_s: f64,
    /// Random part of the delay.
    pub jitter: Jitter,
    /// Packet loss process.
    pub loss: Loss,
    /// Probability that a packet let through arrives twice.
    pub duplicate_p: f64,
    /// Most packets delivered per tick; `None`: unlimited.
    pub capacity_per_tick: Option<u32>,
}

/// Random part of a packet's delay. The total delay is clamped at 0 before it is turned into
/// ticks (where the one-tick minimum then applies). `None {}` has braces so that a stray field
/// next to `kind = "none"` is rejected rather than ignored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Jitter {
    /// No jitter: every packet has the constant delay (the default).
    None {},
    /// Delay + U(-h, h).
    Uniform {
        /// Half width h (s), finite and >= 0.
        half_width_s: f64,
    },
    /// Delay + N(0, std²).
    Normal {
        /// Standard deviation (s), finite and >= 0.
        std_s: f64,
    },
}

/// Packet loss process of a directed link. `None {}` has braces so that a stray field next to
/// `kind = "none"` is rejected rather than ignored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Loss {
    /// Every packet arrives (the default).
    None {},
    /// Every packet is lost independently with probability `p`.
    Bernoulli {
        /// Loss probability in [0, 1].
        p: f64,
    },
    /// Two-state Markov chain (good, bad) per directed link, stepped once per packet; in each
    /// state a packet is lost with that state's probability. Gives loss in bursts: with
    /// `loss_good = 0` and `loss_bad = 1` the mean burst length is 1 / `p_bad_to_good` and the
    /// long-run loss rate `p_good_to_bad` / (`p_good_to_bad` + `p_bad_to_good`).
    GilbertElliott {
        /// Probability of moving from good to bad at a packet, in [0, 1].
        p_good_to_bad: f64,
        /// Probability of moving from bad to good at a packet, in [0, 1].
        p_bad_to_good: f64,
        /// Loss probability in the good state, in [0, 1]; default 0.
        #[serde(default)]
        loss_good: f64,
        /// Loss probability in the bad state, in [0, 1]; default 1.
        #[serde(default = "certain")]
        loss_bad: f64,
    },
    /// A radio whose loss rises with the distance d between sender and receiver, a logistic
    /// path-loss curve: every packet is lost independently with probability
    /// p(d) = 1 / (1 + exp(−(d − `d50_m`) / `width_m`)), one half at `d50_m`.
    Range {
        /// The distance (m) at which half the packets are lost, finite and >= 0.
        d50_m: f64,
        /// How fast the loss rises around `d50_m` (m), finite and > 0: from 12 % to 88 % over
        /// `d50_m` ± 2 `width_m`.
        width_m: f64,
    },
}

impl Default for Jitter {
    fn default() -> Self {
        Jitter::None {}
    }
}

impl Default for Loss {
    fn default() -> Self {
        Loss::None {}
    }
}

/// Serde default of [`Loss::GilbertElliott::loss_bad`].
fn certain() -> f64 {
    1.0
}

impl Loss {
    /// [`Loss::Range`]'s loss probability at distance `distance_m` (m) for a curve with its 50 %
    /// point at `d50_m` and width `width_m`. A distance that is not a number (a receiver with no
    /// position yet) loses the packet.
    pub fn range_probability(distance_m: f64, d50_m: f64, width_m: f64) -> f64 {
        if distance_m.is_nan() {
            return 1.0;
        }
        // exp overflows to +inf far inside the range (p = 0) and underflows to 0 far beyond it
        // (p = 1): both ends are exact.
        1.0 / (1.0 + (-(distance_m - d50_m) / width_m).exp())
    }

    /// The expected number of ticks this loss makes a sender wait, beyond the delay, until one
    /// of its packets (one per tick) gets through: p / (1 − p) for Bernoulli loss (a geometric
    /// number of tries); for a Gilbert–Elliott chain, that at its long-run loss rate p̄ plus the
    /// mean rest of a bad spell met on arrival, π_bad / p_bad_to_good; for range loss, whose
    /// rate depends on where the robots are, `measured` (a run's loss rate) as if Bernoulli. A
    /// loss rate is capped at `cap` < 1.
    pub fn expected_wait_ticks(&self, measured: f64, cap: f64) -> f64 {
        let geometric = |p: f64| {
            let p = p.clamp(0.0, cap);
            p / (1.0 - p)
        };
        match *self {
            Loss::None {} => 0.0,
            Loss::Bernoulli { p } => geometric(p),
            Loss::GilbertElliott {
                p_good_to_bad,
                p_bad_to_good,
                loss_good,
                loss_bad,
            } => {
                let switching = p_good_to_bad + p_bad_to_good;
                let bad = if switching > 0.0 {
                    p_good_to_bad / switching
                } else {
                    0.0
                };
                let rate = bad * loss_bad + (1.0 - bad) * loss_good;
                let spell = if p_bad_to_good > 0.0 {
                    bad / p_bad_to_good
                } else {
                    f64::INFINITY
                };
                geometric(rate) + spell
            }
            Loss::Range { .. } => geometric(measured),
        }
    }
}

/// Why a link configuration (or the tick length it is used with) cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {problem}")]
pub struct LinkConfigError {
    /// Path of the offending field, e.g. `net.link.loss.p` or `net.link.overrides[1].to`.
    pub field: String,
    /// What is wrong with it.
    pub problem: LinkProblem,
}

/// What is wrong with a field of a link configuration.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LinkProblem {
    /// A number is outside its allowed range.
    #[error("expected {expected}, got {got}")]
    OutOfRange {
        /// The allowed range, in words.
        expected: &'static str,
        /// The value found.
        got: f64,
    },
    /// A robot id is not one of the run's.
    #[error("robot {robot} is not in the team of {robots} robots")]
    NotInTeam {
        /// The id found.
        robot: u32,
        /// Number of robots in the run (ids `0..robots`).
        robots: usize,
    },
    /// An override selects no link, or sets nothing on the links it selects (or
    /// `[net.link.grape]` sets nothing at all).
    #[error("{0}")]
    Override(&'static str),
}

/// The allowed range of a configured number.
#[derive(Clone, Copy)]
enum Range {
    /// A finite value >= 0 (durations that may be zero).
    NonNegative,
    /// A finite value > 0 (the tick length).
    Positive,
    /// A probability.
    Probability,
}

impl Range {
    /// The range in words, as error messages print it.
    fn describe(self) -> &'static str {
        match self {
            Range::NonNegative => "a finite number >= 0",
            Range::Positive => "a finite number > 0",
            Range::Probability => "a probability in [0, 1]",
        }
    }

    /// Whether `value` lies in the range (NaN never does).
    fn contains(self, value: f64) -> bool {
        match self {
            Range::NonNegative => value.is_finite() && value >= 0.0,
            Range::Positive => value.is_finite() && value > 0.0,
            Range::Probability => (0.0..=1.0).contains(&value),
        }
    }

    /// `Ok` if `value` lies in the range, else the error naming `field`.
    fn check(self, field: String, value: f64) -> Result<(), LinkConfigError> {
        if self.contains(value) {
            Ok(())
        } else {
            Err(LinkConfigError {
                field,
                problem: LinkProblem::OutOfRange {
                    expected: self.describe(),
                    got: value,
                },
            })
        }
    }
}

/// The error for field `field` with `problem`.
fn refuse(field: String, problem: LinkProblem) -> Result<(), LinkConfigError> {
    Err(LinkConfigError { field, problem })
}

/// Checks a jitter's parameters under `prefix` (`net.link` or `net.link.overrides[i]`).
fn check_jitter(prefix: &str, jitter: &Jitter) -> Result<(), LinkConfigError> {
    let field = |name: &str| format!("{prefix}.jitter.{name}");
    match *jitter {
        Jitter::None {} => Ok(()),
        Jitter::Uniform { half_width_s } => {
            Range::NonNegative.check(field("half_width_s"), half_width_s)
        }
        Jitter::Normal { std_s } => Range::NonNegative.check(field("std_s"), std_s),
    }
}

/// Checks a loss process's parameters under `prefix`.
fn check_loss(prefix: &str, loss: &Loss) -> Result<(), LinkConfigError> {
    use Range::{NonNegative, Positive, Probability};
    let field = |name: &str| format!("{prefix}.loss.{name}");
    match *loss {
        Loss::None {} => Ok(()),
        Loss::Bernoulli { p } => Probability.check(field("p"), p),
        Loss::GilbertElliott {
            p_good_to_bad,
            p_bad_to_good,
            loss_good,
            loss_bad,
        } => {
            Probability.check(field("p_good_to_bad"), p_good_to_bad)?;
            Probability.check(field("p_bad_to_good"), p_bad_to_good)?;
            Probability.check(field("loss_good"), loss_good)?;
            Probability.check(field("loss_bad"), loss_bad)
        }
        Loss::Range { d50_m, width_m } => {
            NonNegative.check(field("d50_m"), d50_m)?;
            Positive.check(field("width_m"), width_m)
        }
    }
}

/// Checks a capacity (packets per tick) under `prefix`.
fn check_capacity(prefix: &str, capacity: u32) -> Result<(), LinkConfigError> {
    if capacity >= 1 {
        return Ok(());
    }
    let problem = LinkProblem::OutOfRange {
        expected: "an integer >= 1",
        got: f64::from(capacity),
    };
    refuse(format!("{prefix}.capacity_per_tick"), problem)
}

/// Checks that robot id `robot` (the field `field`) is one of `robots`.
fn check_robot(field: String, robot: u32, robots: usize) -> Result<(), LinkConfigError> {
    if (robot as usize) < robots {
        Ok(())
    } else {
        refuse(field, LinkProblem::NotInTeam { robot, robots })
    }
}

impl LinkConfig {
    /// Checks every field for a run of `robots` robots; the error names the first offending
    /// field by its path (e.g. "net.link.loss.p: expected a probability in [0, 1], got 1.5",
    /// "net.link.overrides[1].to: robot 12 is not in the team of 9 robots").
    pub fn validate(&self, robots: usize) -> Result<(), LinkConfigError> {
        // The base's values are checked as those of an override that gives them all.
        let base = LinkOverride {
            delay_s: Some(self.delay_s),
            jitter: Some(self.jitter),
            loss: Some(self.loss),
            duplicate_p: Some(self.duplicate_p),
            capacity_per_tick: self.capacity_per_tick,
            ..LinkOverride::default()
        };
        base.check_values("net.link")?;
        check_overrides("net.link.overrides", &self.overrides, robots)?;
        match &self.grape {
            Some(grape) => grape.validate(robots),
            None => Ok(()),
        }
    }

    /// `[net.link]`'s own values, before any override.
    pub fn base(&self) -> LinkParams {
        LinkParams {
            delay_s: self.delay_s,
            jitter: self.jitter,
            loss: self.loss,
            duplicate_p: self.duplicate_p,
            capacity_per_tick: self.capacity_per_tick,
        }
    }

    /// The values of the state link from `from` to `to`: the base with every override that
    /// selects the link applied in order ([`LinkKind::Packet`]'s values).
    pub fn resolve(&self, from: u32, to: u32) -> LinkParams {
        self.resolve_for(LinkKind::Packet, from, to)
    }

    /// The values of the link from `from` to `to` for messages of `kind`: for
    /// [`LinkKind::Packet`], [`LinkConfig::resolve`]; for [`LinkKind::Grape`], those, then
    /// `[net.link.grape]`'s fields, then every `[[net.link.grape.overrides]]` entry that selects
    /// the link, in order (without `[net.link.grape]`, the state link's values).
    pub fn resolve_for(&self, kind: LinkKind, from: u32, to: u32) -> LinkParams {
        self.resolve_from(kind, Some(from), to)
    }

    /// The kind whose links carry GRAPE's messages, and with them the leaders' heartbeats and
    /// gossip: [`LinkKind::Grape`] with `[net.link.grape]`, else [`LinkKind::Packet`].
    pub fn grape_kind(&self) -> LinkKind {
        match self.grape {
            Some(_) => LinkKind::Grape,
            None => LinkKind::Packet,
        }
    }

    /// [`LinkConfig::resolve_for`] where `from: None` stands for a sender that no override names
    /// (as `from` or in `robots`): every such sender's link to `to` has these values.
    pub(super) fn resolve_from(&self, kind: LinkKind, from: Option<u32>, to: u32) -> LinkParams {
        let mut params = self.base();
        apply_selecting(&self.overrides, from, to, &mut params);
        if let (LinkKind::Grape, Some(grape)) = (kind, &self.grape) {
            grape.fields().apply(&mut params);
            apply_selecting(&grape.overrides, from, to, &mut params);
        }
        params
    }

    /// Every robot id an override names (as `from`, `to` or in `robots`, among
    /// `[[net.link.overrides]]` and `[[net.link.grape.overrides]]`), ascending, once. Two links
    /// between robots outside this list have the same values, of either kind.
    pub fn named_robots(&self) -> Vec<u32> {
        let grape = self.grape.iter().flat_map(|g| &g.overrides);
        let mut ids: Vec<u32> = (self.overrides.iter().chain(grape))
            .flat_map(|o| o.from.iter().chain(&o.to).chain(o.robots.iter().flatten()))
            .copied()
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }
}

/// Applies, in order, every entry of `overrides` that selects the link from `from` (`None`: a
/// sender no override names) to `to`.
fn apply_selecting(
    overrides: &[LinkOverride],
    from: Option<u32>,
    to: u32,
    params: &mut LinkParams,
) {
    for entry in overrides.iter().filter(|o| o.selects(from, to)) {
        entry.apply(params);
    }
}

/// Checks every entry of `overrides`, named `{prefix}[i]`, for a run of `robots` robots.
fn check_overrides(
    prefix: &str,
    overrides: &[LinkOverride],
    robots: usize,
) -> Result<(), LinkConfigError> {
    for (i, entry) in overrides.iter().enumerate() {
        entry.validate(&format!("{prefix}[{i}]"), robots)?;
    }
    Ok(())
}

impl GrapeLinkConfig {
    /// The fields this table gives, as an override (that selects nothing by itself).
    fn fields(&self) -> LinkOverride {
        LinkOverride {
            delay_s: self.delay_s,
            jitter: self.jitter,
            loss: self.loss,
            duplicate_p: self.duplicate_p,
            capacity_per_tick: self.capacity_per_tick,
            ..LinkOverride::default()
        }
    }

    /// Checks every field and override, named under `net.link.grape`; a table that sets
    /// nothing is refused (it would change nothing, yet give GRAPE links of its own).
    fn validate(&self, robots: usize) -> Result<(), LinkConfigError> {
        let prefix = "net.link.grape";
        let fields = self.fields();
        if fields.sets_nothing() && self.overrides.is_empty() {
            let problem = "expected at least one of delay_s, jitter, loss, duplicate_p, \
                           capacity_per_tick or a [[net.link.grape.overrides]] entry: an empty \
                           table changes nothing";
            return refuse(prefix.to_owned(), LinkProblem::Override(problem));
        }
        fields.check_values(prefix)?;
        check_overrides("net.link.grape.overrides", &self.overrides, robots)
    }
}

impl LinkOverride {
    /// Whether this entry selects the link from `from` (`None`: a sender no override names) to
    /// `to`.
    fn selects(&self, from: Option<u32>, to: u32) -> bool {
        match &self.robots {
            Some(robots) => from.is_some_and(|f| robots.contains(&f)) || robots.contains(&to),
            None => self.from.is_none_or(|a| Some(a) == from) && self.to.is_none_or(|b| b == to),
        }
    }

    /// Sets the fields this entry gives on `params`.
    fn apply(&self, params: &mut LinkParams) {
        params.delay_s = self.delay_s.unwrap_or(params.delay_s);
        params.jitter = self.jitter.unwrap_or(params.jitter);
        params.loss = self.loss.unwrap_or(params.loss);
        params.duplicate_p = self.duplicate_p.unwrap_or(params.duplicate_p);
        params.capacity_per_tick = self.capacity_per_tick.or(params.capacity_per_tick);
    }

    /// Checks the selector and every field given, naming them under `prefix`.
    fn validate(&self, prefix: &str, robots: usize) -> Result<(), LinkConfigError> {
        self.check_selector(prefix, robots)?;
        if self.sets_nothing() {
            let problem =
                "expected at least one of delay_s, jitter, loss, duplicate_p, capacity_per_tick";
            return refuse(prefix.to_owned(), LinkProblem::Override(problem));
        }
        self.check_values(prefix)
    }

    /// Whether this entry gives none of the five values.
    fn sets_nothing(&self) -> bool {
        self.delay_s.is_none()
            && self.jitter.is_none()
            && self.loss.is_none()
            && self.duplicate_p.is_none()
            && self.capacity_per_tick.is_none()
    }

    /// Checks `from`, `to` and `robots`: either of the two ways to select links, naming
    /// robots of the run, selecting at least one link.
    fn check_selector(&self, prefix: &str, robots: usize) -> Result<(), LinkConfigError> {
        let field = |name: &str| format!("{prefix}.{name}");
        match &self.robots {
            Some(_) if self.from.is_some() || self.to.is_some() => {
                let problem = "expected either robots or from/to, not both";
                return refuse(field("robots"), LinkProblem::Override(problem));
            }
            Some(ids) if ids.is_empty() => {
                let problem = "expected at least one robot id: an empty list selects no link";
                return refuse(field("robots"), LinkProblem::Override(problem));
            }
            Some(ids) => {
                for (j, &id) in ids.iter().enumerate() {
                    check_robot(field(&format!("robots[{j}]")), id, robots)?;
                }
            }
            None if self.from.is_none() && self.to.is_none() => {
                let problem = "expected from, to or robots to select the links it applies to";
                return refuse(prefix.to_owned(), LinkProblem::Override(problem));
            }
            None => {
                if let Some(from) = self.from {
                    check_robot(field("from"), from, robots)?;
                }
                if let Some(to) = self.to {
                    check_robot(field("to"), to, robots)?;
                }
                if self.from.is_some() && self.from == self.to {
                    let problem = "selects no link: from and to name the same robot";
                    return refuse(field("to"), LinkProblem::Override(problem));
                }
            }
        }
        Ok(())
    }

    /// Checks every value given, naming it under `prefix`.
    fn check_values(&self, prefix: &str) -> Result<(), LinkConfigError> {
        if let Some(delay_s) = self.delay_s {
            Range::NonNegative.check(format!("{prefix}.delay_s"), delay_s)?;
        }
        if let Some(jitter) = &self.jitter {
            check_jitter(prefix, jitter)?;
        }
        if let Some(loss) = &self.loss {
            check_loss(prefix, loss)?;
        }
        if let Some(p) = self.duplicate_p {
            Range::Probability.check(format!("{prefix}.duplicate_p"), p)?;
        }
        if let Some(capacity) = self.capacity_per_tick {
            check_capacity(prefix, capacity)?;
        }
        Ok(())
    }
}

/// Checks the tick length (s) the link model turns delays into ticks with.
pub(super) fn check_tick(dt_s: f64) -> Result<(), LinkConfigError> {
    Range::Positive.check("dt_s".to_owned(), dt_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_expected_wait_is_geometric_and_a_bad_spell_adds_its_mean_rest() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert_eq!(Loss::None {}.expected_wait_ticks(0.3, 0.95), 0.0);
        assert!(close(
            Loss::Bernoulli { p: 0.5 }.expected_wait_ticks(0.0, 0.95),
            1.0
        ));
        // pi_bad = 0.1 / 0.5 = 0.2, the loss rate 0.2 (0.25 ticks), a bad spell's rest 0.2 / 0.4.
        let bursts = Loss::GilbertElliott {
            p_good_to_bad: 0.1,
            p_bad_to_good: 0.4,
            loss_good: 0.0,
            loss_bad: 1.0,
        };
        assert!(close(bursts.expected_wait_ticks(0.0, 0.95), 0.75));
        let radio = Loss::Range {
            d50_m: 5.0,
            width_m: 1.0,
        };
        assert!(close(radio.expected_wait_ticks(0.5, 0.95), 1.0));
        // A certain loss is capped: 0.95 / 0.05 ticks, not infinity.
        assert!(close(
            Loss::Bernoulli { p: 1.0 }.expected_wait_ticks(0.0, 0.95),
            19.0
        ));
    }
}
