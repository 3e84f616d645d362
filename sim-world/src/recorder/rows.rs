//! The messages of the data channels `/localization`, `/controls` and `/link`.

use broker_free_net::link::LinkCounters;
use broker_free_net::message::ControlMsg;
use serde::Serialize;

/// A `/localization` message.
#[derive(Serialize)]
pub(super) struct LocalizationMsg<'a> {
    pub(super) tick: u64,
    pub(super) t: f64,
    pub(super) positions: &'a [[f64; 2]],
    pub(super) stopped: &'a [bool],
}

/// A `/controls` or `/link` message: one row per robot that answered.
#[derive(Serialize)]
pub(super) struct PerRobot<T> {
    tick: u64,
    t: f64,
    robots: Vec<T>,
}

/// The `PerRobot` message of tick `tick` at `t`: `row` of every robot that has an answer.
pub(super) fn per_robot<T>(
    tick: u64,
    t: f64,
    answers: &[Option<ControlMsg>],
    row: impl Fn(u32, &ControlMsg) -> T,
) -> PerRobot<T> {
    let robots = answers
        .iter()
        .enumerate()
        .filter_map(|(id, a)| a.as_ref().map(|c| row(id as u32, c)))
        .collect();
    PerRobot { tick, t, robots }
}

/// One robot's diagnostics on `/controls`.
#[derive(Serialize)]
pub(super) struct ControlRow {
    id: u32,
    u: [f64; 2],
    error: [f64; 2],
    coupling: f64,
    cluster: i32,
    evolution: u32,
    stamp: f64,
    h: [f64; 2],
    flags: u8,
    gain: f64,
    weight: f64,
}

impl ControlRow {
    pub(super) fn new(id: u32, c: &ControlMsg) -> ControlRow {
        ControlRow {
            id,
            u: c.control,
            error: c.error,
            coupling: c.coupling,
            cluster: c.cluster,
            evolution: c.evolution,
            stamp: c.stamp,
            h: c.offset,
            flags: c.flags,
            gain: c.gain,
            weight: c.weight,
        }
    }
}

/// One robot's counters on `/link`.
#[derive(Serialize)]
pub(super) struct LinkRow {
    id: u32,
    /// The link model's counts, as fields of the row.
    #[serde(flatten)]
    link: LinkCounters,
    malformed: u64,
    from_the_future: u64,
    no_link: u64,
    partitioned: u64,
    /// The counts of GRAPE's messages on their own links (`[net.link.grape]`), once its GRAPE
    /// link model has been offered one; left out before, and always without the split.
    #[serde(skip_serializing_if = "Option::is_none")]
    grape: Option<LinkCounters>,
}

impl LinkRow {
    pub(super) fn new(id: u32, c: &ControlMsg) -> LinkRow {
        let [malformed, from_the_future, no_link, partitioned] = c.reject_counts;
        LinkRow {
            id,
            link: LinkCounters::from_array(c.link_counts),
            malformed,
            from_the_future,
            no_link,
            partitioned,
            grape: (c.grape_link_counts != [0; 6])
                .then(|| LinkCounters::from_array(c.grape_link_counts)),
        }
    }
}
