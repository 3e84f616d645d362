//! Reading a run directory's files: `trace.csv`, `errors.csv`, `summary.json` and `scene.json`.
//! Every error names the file, and for the CSV files the line.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::str::FromStr;

use anyhow::{Context, Result, anyhow, bail, ensure};
use broker_free_net::geometry::ObstacleShape;
use corral_world::config::Arena;
use corral_world::events::Event;
use corral_world::phases::HomeRegion;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// The header line of `trace.csv`.
const TRACE_HEADER: &str = "t,robot,role,x,y,u_x,u_y,cluster";

/// A robot's role, as `trace.csv` names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// A target (an explorer).
    Target,
    /// A leader (a rescuer).
    Leader,
    /// A follower (a lost robot).
    Follower,
}

impl FromStr for Role {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Role> {
        match s {
            "target" => Ok(Role::Target),
            "leader" => Ok(Role::Leader),
            "follower" => Ok(Role::Follower),
            _ => bail!("role must be target, leader or follower, found {s:?}"),
        }
    }
}

/// One robot at one traced tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Simulated time (s).
    pub t: f64,
    /// Position (m).
    pub pos: (f64, f64),
    /// Role at that tick.
    pub role: Role,
    /// The target index of the robot's cluster, if it has one.
    pub cluster: Option<u32>,
}

/// `trace.csv`: the traced ticks' times, and each robot's samples in time order.
#[derive(Debug, Default)]
pub struct Trace {
    /// The traced ticks' times, increasing.
    pub times: Vec<f64>,
    /// Robot id → its samples, in time order.
    pub robots: BTreeMap<u32, Vec<Sample>>,
}

impl Trace {
    /// Appends a row; rows must come in time order, each robot at most once a tick.
    fn push(&mut self, robot: u32, sample: Sample) -> Result<()> {
        match self.times.last() {
            Some(&last) if sample.t < last => {
                bail!("t = {} is before the previous row's t = {last}", sample.t)
            }
            Some(&last) if sample.t == last => {}
            _ => self.times.push(sample.t),
        }
        let samples = self.robots.entry(robot).or_default();
        ensure!(
            samples.last().is_none_or(|s| s.t < sample.t),
            "robot {robot} appears twice at t = {}",
            sample.t
        );
        samples.push(sample);
        Ok(())
    }

    /// The traced tick's time nearest `t`.
    pub fn nearest_tick(&self, t: f64) -> f64 {
        let i = self.times.partition_point(|&x| x < t);
        let before = i.checked_sub(1).and_then(|j| self.times.get(j));
        match (before, self.times.get(i)) {
            (Some(&b), Some(&a)) => {
                if t - b <= a - t {
                    b
                } else {
                    a
                }
            }
            (Some(&b), None) => b,
            (None, Some(&a)) => a,
            (None, None) => t,
        }
    }

    /// The first and last traced times.
    pub fn span(&self) -> (f64, f64) {
        match (self.times.first(), self.times.last()) {
            (Some(&first), Some(&last)) => (first, last),
            _ => (0.0, 0.0),
        }
    }
}

/// The last of a robot's `samples` (in time order) at or before `t`.
pub fn sample_at(samples: &[Sample], t: f64) -> Option<&Sample> {
    let i = samples.partition_point(|s| s.t <= t);
    i.checked_sub(1).and_then(|j| samples.get(j))
}

/// A robot's `samples` (in time order) from `from` to `to`, both included.
pub fn samples_between(samples: &[Sample], from: f64, to: f64) -> &[Sample] {
    let start = samples.partition_point(|s| s.t < from);
    let end = samples.partition_point(|s| s.t <= to).max(start);
    &samples[start..end]
}

/// One row of `errors.csv` (see [`crate::run::ERRORS_HEADER`]); a value that does not exist
/// at that tick (an empty field) is NaN.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorSample {
    /// Simulated time (s).
    pub t: f64,
    /// ‖ξ_L(t)‖ of eq. (15), the leaders' formation error (m).
    pub formation: f64,
    /// The RMS distance of the leaders to their slots (m).
    pub slot: f64,
    /// ‖ς_F(t)‖ of eq. (23), the followers' containment error (m).
    pub containment: f64,
    /// Mean ‖u‖ of the live leaders (m/s).
    pub leader_speed: f64,
    /// Mean ‖u‖ of the active followers (m/s).
    pub follower_speed: f64,
    /// Input reversals per robot and second.
    pub reversals_per_s: f64,
}

/// What the figures need of `summary.json`.
#[derive(Clone, Debug, Deserialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Events in time order.
    #[serde(default)]
    pub events: Vec<Event>,
}

/// `scene.json`: the arena, the obstacles and when to take snapshots.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Scene {
    /// The arena's bounds.
    pub arena: Arena,
    /// A robot's radius (m).
    pub robot_radius: f64,
    /// Obstacles.
    #[serde(default)]
    pub obstacles: Vec<ObstacleShape>,
    /// Times (s) of the snapshot panels; empty for six evenly spaced ones.
    #[serde(default)]
    pub snapshots: Vec<f64>,
    /// The home region, if the scenario has one.
    #[serde(default)]
    pub home: Option<HomeRegion>,
}

/// Reads `trace.csv` at `path`, streaming.
pub fn read_trace(path: &Path) -> Result<Trace> {
    let mut trace = Trace::default();
    read_csv(path, TRACE_HEADER, |line| {
        let (robot, sample) = parse_trace_row(line)?;
        trace.push(robot, sample)
    })?;
    ensure!(!trace.times.is_empty(), "{} has no rows", path.display());
    Ok(trace)
}

/// Reads `errors.csv` at `path`.
pub fn read_errors(path: &Path) -> Result<Vec<ErrorSample>> {
    let mut rows = Vec::new();
    read_csv(path, crate::run::ERRORS_HEADER.trim_end(), |line| {
        rows.push(parse_error_row(line)?);
        Ok(())
    })?;
    ensure!(!rows.is_empty(), "{} has no rows", path.display());
    Ok(rows)
}

/// Reads `summary.json` at `path`.
pub fn read_summary(path: &Path) -> Result<Summary> {
    read_json(path)
}

/// Reads `scene.json` at `path` and checks its arena.
pub fn read_scene(path: &Path) -> Result<Scene> {
    let scene: Scene = read_json(path)?;
    let Arena { min, max } = scene.arena.clone();
    ensure!(
        min.iter().chain(&max).all(|v| v.is_finite()) && min[0] < max[0] && min[1] < max[1],
        "{}: the arena's min {min:?} must be below its max {max:?}",
        path.display()
    );
    Ok(scene)
}

/// Parses the JSON file at `path`.
fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("cannot parse {}", path.display()))
}

/// Calls `row` with each non-blank line after the header of the CSV file at `path`; errors
/// name the file and the line.
fn read_csv(path: &Path, header: &str, mut row: impl FnMut(&str) -> Result<()>) -> Result<()> {
    let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let mut lines = BufReader::new(file).lines();
    let first = lines
        .next()
        .with_context(|| format!("{} is empty", path.display()))?
        .with_context(|| format!("cannot read {}", path.display()))?;
    ensure!(
        first.trim_end() == header,
        "{}, line 1: expected the header {header:?}, found {first:?}",
        path.display()
    );
    for (i, line) in lines.enumerate() {
        let number = i + 2;
        let at = || format!("{}, line {number}", path.display());
        let line = line.with_context(at)?;
        let line = line.trim_end();
        if !line.is_empty() {
            row(line).with_context(at)?;
        }
    }
    Ok(())
}

/// A `trace.csv` row: the robot and its sample.
fn parse_trace_row(line: &str) -> Result<(u32, Sample)> {
    let [t, robot, role, x, y, u_x, u_y, cluster] = fields(line)?;
    finite(u_x, "u_x")?;
    finite(u_y, "u_y")?;
    let cluster = match number::<i64>(cluster, "cluster")? {
        -1 => None,
        c => Some(
            u32::try_from(c)
                .map_err(|_| anyhow!("cluster must be -1 or a target index, found {c}"))?,
        ),
    };
    let sample = Sample {
        t: finite(t, "t")?,
        pos: (finite(x, "x")?, finite(y, "y")?),
        role: role.parse()?,
        cluster,
    };
    Ok((number(robot, "robot")?, sample))
}

/// An `errors.csv` row.
fn parse_error_row(line: &str) -> Result<ErrorSample> {
    let [
        t,
        formation,
        slot,
        containment,
        leader_speed,
        follower_speed,
        reversals,
    ] = fields(line)?;
    let optional = |field: &str, name: &str| {
        if field.is_empty() {
            Ok(f64::NAN)
        } else {
            number(field, name)
        }
    };
    Ok(ErrorSample {
        t: finite(t, "t")?,
        formation: optional(formation, "formation")?,
        slot: optional(slot, "slot")?,
        containment: optional(containment, "containment")?,
        leader_speed: number(leader_speed, "leader_speed")?,
        follower_speed: number(follower_speed, "follower_speed")?,
        reversals_per_s: number(reversals, "reversals_per_s")?,
    })
}

/// The `N` comma-separated fields of `line`, trimmed.
fn fields<const N: usize>(line: &str) -> Result<[&str; N]> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    <[&str; N]>::try_from(fields)
        .map_err(|f| anyhow!("expected {N} comma-separated fields, found {}", f.len()))
}

/// `field`, the column `name`, as a number.
fn number<T: FromStr>(field: &str, name: &str) -> Result<T> {
    field
        .parse()
        .map_err(|_| anyhow!("{name} is not a valid number: {field:?}"))
}

/// `field`, the column `name`, as a finite number.
fn finite(field: &str, name: &str) -> Result<f64> {
    let value: f64 = number(field, name)?;
    ensure!(value.is_finite(), "{name} is not finite: {field:?}");
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64) -> Sample {
        Sample {
            t,
            pos: (t, -t),
            role: Role::Leader,
            cluster: None,
        }
    }

    #[test]
    fn parses_a_trace_row() {
        let (robot, s) = parse_trace_row("1.50,7,follower,0.25,-3,0.1,0,2").unwrap();
        assert_eq!(robot, 7);
        assert_eq!(
            s,
            Sample {
                t: 1.5,
                pos: (0.25, -3.0),
                role: Role::Follower,
                cluster: Some(2)
            }
        );
        let (_, s) = parse_trace_row("0.00,0,target,1,2,0,0,-1").unwrap();
        assert_eq!((s.role, s.cluster), (Role::Target, None));
    }

    #[test]
    fn rejects_malformed_trace_rows() {
        for (line, says) in [
            ("0.00,0,target,1,2,0,0", "expected 8"),
            ("0.00,0,target,1,2,0,0,-1,9", "expected 8"),
            ("0.00,0,pilot,1,2,0,0,-1", "role"),
            ("0.00,0,target,one,2,0,0,-1", "x is not"),
            ("0.00,0,target,1,NaN,0,0,-1", "y is not finite"),
            ("0.00,-1,target,1,2,0,0,-1", "robot"),
            ("0.00,0,target,1,2,0,0,-2", "cluster must be"),
        ] {
            let err = parse_trace_row(line).unwrap_err().to_string();
            assert!(err.contains(says), "{line}: {err}");
        }
    }

    #[test]
    fn trace_rows_must_come_in_time_order() {
        let mut trace = Trace::default();
        trace.push(0, sample(0.0)).unwrap();
        trace.push(1, sample(0.0)).unwrap();
        trace.push(0, sample(0.1)).unwrap();
        assert!(trace.push(1, sample(0.05)).is_err());
        assert!(trace.push(0, sample(0.1)).is_err());
        assert_eq!(trace.times, [0.0, 0.1]);
        assert_eq!(trace.span(), (0.0, 0.1));
    }

    #[test]
    fn finds_ticks_and_samples_by_time() {
        let mut trace = Trace::default();
        for t in [0.0, 1.0, 2.0, 3.0] {
            trace.push(0, sample(t)).unwrap();
        }
        assert_eq!(trace.nearest_tick(-5.0), 0.0);
        assert_eq!(trace.nearest_tick(1.4), 1.0);
        assert_eq!(trace.nearest_tick(1.6), 2.0);
        assert_eq!(trace.nearest_tick(9.0), 3.0);
        let samples = &trace.robots[&0];
        assert_eq!(sample_at(samples, -0.1), None);
        assert_eq!(sample_at(samples, 2.5).map(|s| s.t), Some(2.0));
        let times = |s: &[Sample]| s.iter().map(|s| s.t).collect::<Vec<_>>();
        assert_eq!(times(samples_between(samples, 0.5, 2.0)), [1.0, 2.0]);
        assert!(samples_between(samples, 5.0, 1.0).is_empty());
    }

    #[test]
    fn parses_error_rows_with_empty_values() {
        let row = parse_error_row("2.00,0.5,0.1,,0.3,0,0").unwrap();
        assert_eq!((row.t, row.formation, row.slot), (2.0, 0.5, 0.1));
        assert!(row.containment.is_nan());
        assert_eq!(row.leader_speed, 0.3);
        assert!(parse_error_row("2.00,0.5").is_err());
        assert!(
            parse_error_row("2.00,,,,,0,0").is_err(),
            "a speed is never empty"
        );
    }

    #[test]
    fn parses_a_scene() {
        let scene: Scene = serde_json::from_str(
            r#"{"arena": {"min": [-12.0,-12.0], "max": [12.0,12.0]},
                "robot_radius": 0.05,
                "obstacles": [{"kind":"circle","center":[0,0],"radius":1.0},
                              {"kind":"box","center":[0,-1],"half_extents":[1.0,0.6]},
                              {"kind":"polygon","points":[[0,0],[1,0],[0,1]]}],
                "snapshots": [0.0, 10.0],
                "home": null}"#,
        )
        .unwrap();
        assert_eq!(scene.obstacles.len(), 3);
        assert_eq!(
            scene.obstacles[1],
            ObstacleShape::Box {
                center: [0.0, -1.0],
                half_extents: [1.0, 0.6]
            }
        );
        assert_eq!(scene.snapshots, [0.0, 10.0]);
        assert_eq!(scene.home, None);
        let bare: Scene =
            serde_json::from_str(r#"{"arena": {"min": [0,0], "max": [1,1]}, "robot_radius": 0.1}"#)
                .unwrap();
        assert!(bare.obstacles.is_empty() && bare.snapshots.is_empty() && bare.home.is_none());
    }
}
