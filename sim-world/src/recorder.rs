//! The run's recording, `run.mcap`: the robots' states and diagnostics as JSON channels, and a
//! `foxglove.SceneUpdate` channel that Foxglove draws as a moving picture of the arena.
//!
//! | topic | schema | content | cadence |
//! | --- | --- | --- | --- |
//! | `/localization` | `corral.Localization` | tick, t, positions, stopped | every `every` ticks |
//! | `/controls` | `corral.Controls` | per answering robot: u_i, ξ_i or ς_i, c_i, cluster, σ^i, τ^i, h_i, flags | every `every` ticks |
//! | `/link` | `corral.Link` | per answering robot: link-model and rejection counters | every `every` ticks |
//! | `/events` | `corral.Event` | one message per [`Event`] | as recorded |
//! | `/scene` | `foxglove.SceneUpdate` | robots, target labels, obstacles, arena, cluster hulls | every `scene_every` ticks |
//!
//! Every channel is JSON with a JSON Schema. Log times are simulated time in nanoseconds and
//! never decrease; the scene lies in the plane z = 0 of frame `arena`.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use broker_free_net::geometry::ObstacleShape;
use broker_free_net::localization::Localization;
use broker_free_net::message::{ControlMsg, Role};
use mcap::records::MessageHeader;
use mcap::{Compression, McapError, WriteOptions, Writer};
use serde::Serialize;
use serde_json::Value;

use crate::config::Arena;
use crate::events::Event;
use crate::hull::convex_hull;

/// What the recorder needs to know about a run before its first tick.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneInfo {
    /// Every robot's role, indexed by robot id.
    pub roles: Vec<Role>,
    /// The static obstacles, drawn as outlines.
    pub obstacles: Vec<ObstacleShape>,
    /// Radius of every robot's body (m): the size of its sphere.
    pub robot_radius: f64,
    /// The arena, drawn as an outline.
    pub arena: Arena,
    /// Simulation step dt (s): tick k is logged at t = k·dt.
    pub dt: f64,
    /// `/localization`, `/controls` and `/link` are written every this many ticks (0 counts as 1).
    pub every: u64,
    /// `/scene` is written every this many ticks (0 counts as 1), e.g. 10 for 10 Hz at dt 0.01.
    pub scene_every: u64,
}

/// Why recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The MCAP header could not be written.
    #[error("starting the recording: {0}")]
    Open(#[source] McapError),
    /// A schema or channel could not be added.
    #[error("adding channel {topic}: {source}")]
    Register {
        /// The channel's topic.
        topic: &'static str,
        /// What the MCAP writer reported.
        source: McapError,
    },
    /// A message could not be serialized to JSON.
    #[error("encoding a {topic} message: {source}")]
    Encode {
        /// The channel's topic.
        topic: &'static str,
        /// What serde_json reported.
        source: serde_json::Error,
    },
    /// A message could not be written.
    #[error("writing a {topic} message: {source}")]
    Write {
        /// The channel's topic.
        topic: &'static str,
        /// What the MCAP writer reported.
        source: McapError,
    },
    /// The summary and footer could not be written.
    #[error("finishing the recording: {0}")]
    Finish(#[source] McapError),
    /// The finished recording could not be flushed.
    #[error("flushing the recording: {0}")]
    Flush(#[source] std::io::Error),
    /// The time step is not a finite number > 0.
    #[error("dt must be a finite number > 0, got {0}")]
    InvalidDt(f64),
    /// A per-robot slice does not have one entry per robot of the team.
    #[error("{what} has {got} entries, the team has {expected} robots")]
    TeamSize {
        /// Which slice.
        what: &'static str,
        /// Robots in the team.
        expected: usize,
        /// Entries given.
        got: usize,
    },
}

/// The recording of one run into `W` (a `BufWriter<File>` for `run.mcap`; the MCAP writer seeks
/// back to patch chunk headers, hence `Seek`).
pub struct Recorder<W: Write + Seek> {
    sink: Sink<W>,
    scene: Scene,
    dt: f64,
    every: u64,
    scene_every: u64,
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a zstd-compressed recording into `writer`: writes the header, the schemas and the
    /// channels.
    pub fn create(writer: W, scene: SceneInfo) -> Result<Self, RecorderError> {
        if !(scene.dt.is_finite() && scene.dt > 0.0) {
            return Err(RecorderError::InvalidDt(scene.dt));
        }
        Ok(Recorder {
            sink: Sink::open(writer)?,
            dt: scene.dt,
            every: scene.every.max(1),
            scene_every: scene.scene_every.max(1),
            scene: Scene::new(scene),
        })
    }

    /// Records tick `loc.tick` at t = tick·dt: `answers[id]` is robot `id`'s answer (this tick's,
    /// or its latest), `None` if it has none. Writes the data channels on every `every`-th tick
    /// and the scene on every `scene_every`-th.
    pub fn record_tick(
        &mut self,
        loc: &Localization,
        answers: &[Option<ControlMsg>],
    ) -> Result<(), RecorderError> {
        let robots = self.scene.roles.len();
        check_len("localization positions", robots, loc.positions.len())?;
        check_len("localization stopped", robots, loc.stopped.len())?;
        check_len("answers", robots, answers.len())?;
        let t = loc.tick as f64 * self.dt;
        let data = loc.tick.is_multiple_of(self.every);
        let scene = loc.tick.is_multiple_of(self.scene_every);
        if !(data || scene) {
            return Ok(());
        }
        let log_time = self.sink.log_time(t);
        if data {
            let localization = LocalizationMsg {
                tick: loc.tick,
                t,
                positions: &loc.positions,
                stopped: &loc.stopped,
            };
            self.sink
                .write(Topic::Localization, log_time, &localization)?;
            let controls = per_robot(loc.tick, t, answers, ControlRow::new);
            self.sink.write(Topic::Controls, log_time, &controls)?;
            let link = per_robot(loc.tick, t, answers, LinkRow::new);
            self.sink.write(Topic::Link, log_time, &link)?;
        }
        if scene {
            let update = self.scene.update(loc, answers, Time::from_nanos(log_time));
            self.sink.write(Topic::Scene, log_time, &update)?;
        }
        Ok(())
    }

    /// Records `event` on `/events`, logged at its time `event.t` (or at the latest log time
    /// so far, if that is later).
    pub fn record_event(&mut self, event: &Event) -> Result<(), RecorderError> {
        let log_time = self.sink.log_time(event.t);
        self.sink.write(Topic::Events, log_time, event)
    }

    /// Writes the summary and footer, flushes and returns the writer.
    pub fn finish(self) -> Result<W, RecorderError> {
        let mut mcap = self.sink.mcap;
        mcap.finish().map_err(RecorderError::Finish)?;
        let mut writer = mcap.into_inner();
        writer.flush().map_err(RecorderError::Flush)?;
        Ok(writer)
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), RecorderError> {
    if expected == got {
        Ok(())
    } else {
        Err(RecorderError::TeamSize {
            what,
            expected,
            got,
        })
    }
}

/// The recording's channels.
#[derive(Clone, Copy)]
enum Topic {
    Localization,
    Controls,
    Link,
    Events,
    Scene,
}

impl Topic {
    const ALL: [Topic; 5] = [
        Topic::Localization,
        Topic::Controls,
        Topic::Link,
        Topic::Events,
        Topic::Scene,
    ];

    fn name(self) -> &'static str {
        match self {
            Topic::Localization => "/localization",
            Topic::Controls => "/controls",
            Topic::Link => "/link",
            Topic::Events => "/events",
            Topic::Scene => "/scene",
        }
    }

    fn schema_name(self) -> &'static str {
        match self {
            Topic::Localization => "corral.Localization",
            Topic::Controls => "corral.Controls",
            Topic::Link => "corral.Link",
            Topic::Events => "corral.Event",
            Topic::Scene => "foxglove.SceneUpdate",
        }
    }

    fn schema(self) -> Value {
        match self {
            Topic::Localization => schema::localization(),
            Topic::Controls => schema::controls(),
            Topic::Link => schema::link(),
            Topic::Events => schema::event(),
            Topic::Scene => schema::scene_update(),
        }
    }
}

/// The MCAP writer with one channel per [`Topic`]: serializes a message to JSON and writes it.
struct Sink<W: Write + Seek> {
    mcap: Writer<W>,
    channels: [u16; Topic::ALL.len()],
    sequences: [u32; Topic::ALL.len()],
    buf: Vec<u8>,
    last_log_time: u64,
}

impl<W: Write + Seek> Sink<W> {
    fn open(writer: W) -> Result<Self, RecorderError> {
        // Compress on the calling thread: the cores belong to the robots' processes.
        let mut mcap = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            .create(writer)
            .map_err(RecorderError::Open)?;
        let mut channels = [0; Topic::ALL.len()];
        for topic in Topic::ALL {
            channels[topic as usize] = register(&mut mcap, topic)?;
        }
        Ok(Sink {
            mcap,
            channels,
            sequences: [0; Topic::ALL.len()],
            buf: Vec::new(),
            last_log_time: 0,
        })
    }

    /// The log time of simulated time `t` (s) in nanoseconds, raised to the latest so far so
    /// that log times never decrease.
    fn log_time(&mut self, t: f64) -> u64 {
        // `as` saturates: a negative time gives 0 and NaN gives 0, both then raised.
        let nanos = (t * 1e9).round() as u64;
        self.last_log_time = self.last_log_time.max(nanos);
        self.last_log_time
    }

    fn write(
        &mut self,
        topic: Topic,
        log_time: u64,
        message: &impl Serialize,
    ) -> Result<(), RecorderError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, message).map_err(|source| RecorderError::Encode {
            topic: topic.name(),
            source,
        })?;
        let sequence = &mut self.sequences[topic as usize];
        let header = MessageHeader {
            channel_id: self.channels[topic as usize],
            sequence: *sequence,
            log_time,
            publish_time: log_time,
        };
        *sequence = sequence.wrapping_add(1);
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| RecorderError::Write {
                topic: topic.name(),
                source,
            })
    }
}

fn register<W: Write + Seek>(mcap: &mut Writer<W>, topic: Topic) -> Result<u16, RecorderError> {
    let schema = serde_json::to_vec(&topic.schema()).map_err(|source| RecorderError::Encode {
        topic: topic.name(),
        source,
    })?;
    let failed = |source| RecorderError::Register {
        topic: topic.name(),
        source,
    };
    let schema_id = mcap
        .add_schema(topic.schema_name(), "jsonschema", &schema)
        .map_err(failed)?;
    mcap.add_channel(schema_id, topic.name(), "json", &BTreeMap::new())
        .map_err(failed)
}

/// A `/localization` message.
#[derive(Serialize)]
struct LocalizationMsg<'a> {
    tick: u64,
    t: f64,
    positions: &'a [[f64; 2]],
    stopped: &'a [bool],
}

/// A `/controls` or `/link` message: one row per robot that answered.
#[derive(Serialize)]
struct PerRobot<T> {
    tick: u64,
    t: f64,
    robots: Vec<T>,
}

fn per_robot<T>(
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
struct ControlRow {
    id: u32,
    u: [f64; 2],
    error: [f64; 2],
    coupling: f64,
    cluster: i32,
    evolution: u32,
    stamp: f64,
    h: [f64; 2],
    flags: u8,
}

impl ControlRow {
    fn new(id: u32, c: &ControlMsg) -> ControlRow {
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
        }
    }
}

/// One robot's counters on `/link`.
#[derive(Serialize)]
struct LinkRow {
    id: u32,
    offered: u64,
    delivered: u64,
    dropped: u64,
    malformed: u64,
    from_the_future: u64,
    no_link: u64,
}

impl LinkRow {
    fn new(id: u32, c: &ControlMsg) -> LinkRow {
        let [offered, delivered, dropped] = c.link_counts;
        let [malformed, from_the_future, no_link] = c.reject_counts;
        LinkRow {
            id,
            offered,
            delivered,
            dropped,
            malformed,
            from_the_future,
            no_link,
        }
    }
}

/// The frame every scene entity is drawn in.
const FRAME: &str = "arena";
/// Points on the outline of a circular obstacle.
const CIRCLE_SEGMENTS: usize = 48;
/// Width of outlines and hulls (m).
const LINE_THICKNESS: f64 = 0.02;
/// Foxglove's `LineType.LINE_LOOP`.
const LINE_LOOP: u8 = 1;

const TARGET: Color = Color::rgb(0.9, 0.15, 0.15);
const FOLLOWER: Color = Color::rgb(0.2, 0.8, 0.3);
const STOPPED: Color = Color::rgb(0.45, 0.45, 0.45);
const UNCLUSTERED: Color = Color::rgb(0.92, 0.92, 0.92);
const OBSTACLE: Color = Color::rgb(0.8, 0.75, 0.65);
const ARENA: Color = Color::rgb(0.55, 0.55, 0.6);
/// Cluster k's leaders and hull are drawn in `PALETTE[k % 8]`.
const PALETTE: [Color; 8] = [
    Color::rgb(0.25, 0.45, 0.95),
    Color::rgb(1.0, 0.6, 0.1),
    Color::rgb(0.6, 0.3, 0.9),
    Color::rgb(0.1, 0.8, 0.9),
    Color::rgb(0.95, 0.3, 0.75),
    Color::rgb(0.95, 0.9, 0.2),
    Color::rgb(0.6, 0.4, 0.2),
    Color::rgb(0.1, 0.55, 0.5),
];

/// What the scene draws, with the static outlines computed once.
struct Scene {
    roles: Vec<Role>,
    robot_radius: f64,
    targets: usize,
    outlines: Vec<Outline>,
}

/// A static closed outline: the arena or an obstacle.
struct Outline {
    id: String,
    color: Color,
    points: Vec<[f64; 2]>,
}

impl Scene {
    fn new(info: SceneInfo) -> Scene {
        let [x0, y0] = info.arena.min;
        let [x1, y1] = info.arena.max;
        let arena = Outline {
            id: "arena".into(),
            color: ARENA,
            points: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
        };
        let obstacles = info.obstacles.iter().enumerate().map(|(i, o)| Outline {
            id: format!("obstacle/{i}"),
            color: OBSTACLE,
            points: outline(o),
        });
        Scene {
            targets: info.roles.iter().filter(|r| **r == Role::Target).count(),
            roles: info.roles,
            robot_radius: info.robot_radius,
            outlines: std::iter::once(arena).chain(obstacles).collect(),
        }
    }

    /// One entity per robot, per cluster hull, per obstacle and the arena.
    fn update(
        &self,
        loc: &Localization,
        answers: &[Option<ControlMsg>],
        stamp: Time,
    ) -> SceneUpdate {
        // A rescuer that has not joined yet is nowhere (NaN) and not drawn.
        let robots = (0..self.roles.len())
            .filter(|&id| loc.positions[id].iter().all(|v| v.is_finite()))
            .map(|id| self.robot(id, loc, answers[id].as_ref(), stamp));
        let hulls = self
            .hull_members(loc, answers)
            .into_iter()
            .enumerate()
            .map(|(k, members)| hull(k, &members, stamp));
        let outlines = self.outlines.iter().map(|o| {
            let mut entity = Entity::new(stamp, o.id.clone());
            entity.lines.push(Line::closed(&o.points, o.color));
            entity
        });
        SceneUpdate {
            deletions: [],
            entities: robots.chain(hulls).chain(outlines).collect(),
        }
    }

    /// The cluster index a robot reports, if it is a target of this run.
    fn cluster(&self, answer: Option<&ControlMsg>) -> Option<usize> {
        let k = answer?.cluster;
        usize::try_from(k).ok().filter(|&k| k < self.targets)
    }

    fn robot(
        &self,
        id: usize,
        loc: &Localization,
        answer: Option<&ControlMsg>,
        stamp: Time,
    ) -> Entity {
        let role = self.roles[id];
        let cluster = self.cluster(answer);
        let color = match (loc.stopped[id], role, cluster) {
            (true, _, _) => STOPPED,
            (_, Role::Target, _) => TARGET,
            (_, Role::Follower, _) => FOLLOWER,
            (_, Role::Leader, Some(k)) => PALETTE[k % PALETTE.len()],
            (_, Role::Leader, None) => UNCLUSTERED,
        };
        let p = loc.positions[id];
        let diameter = 2.0 * self.robot_radius;
        let mut entity = Entity::new(stamp, format!("robot/{id}"));
        entity.metadata = vec![
            KeyValue::new("role", role.name().to_string()),
            KeyValue::new("cluster", cluster.map_or("none".into(), |k| k.to_string())),
        ];
        entity.spheres.push(Sphere {
            pose: Pose::at(p),
            size: Vec3::new(diameter, diameter, diameter),
            color,
        });
        if role == Role::Target {
            entity.texts.push(Text::label(
                [p[0], p[1] + 2.0 * diameter],
                format!("target {id}"),
            ));
        }
        entity
    }

    /// The positions of each cluster's live leaders, one list per target.
    fn hull_members(
        &self,
        loc: &Localization,
        answers: &[Option<ControlMsg>],
    ) -> Vec<Vec<[f64; 2]>> {
        let mut members = vec![Vec::new(); self.targets];
        for (id, role) in self.roles.iter().enumerate() {
            if *role != Role::Leader || loc.stopped[id] {
                continue;
            }
            if let Some(k) = self.cluster(answers[id].as_ref()) {
                members[k].push(loc.positions[id]);
            }
        }
        members
    }
}

/// Cluster `k`'s hull: the convex hull of its live leaders as a line loop (none for fewer than
/// two leaders).
fn hull(k: usize, members: &[[f64; 2]], stamp: Time) -> Entity {
    let mut entity = Entity::new(stamp, format!("hull/{k}"));
    let points = convex_hull(members);
    if points.len() >= 2 {
        entity
            .lines
            .push(Line::closed(&points, PALETTE[k % PALETTE.len()]));
    }
    entity
}

/// The outline of an obstacle: a polygon through its boundary.
fn outline(shape: &ObstacleShape) -> Vec<[f64; 2]> {
    match shape {
        ObstacleShape::Circle { center, radius } => (0..CIRCLE_SEGMENTS)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / CIRCLE_SEGMENTS as f64;
                [center[0] + radius * a.cos(), center[1] + radius * a.sin()]
            })
            .collect(),
        ObstacleShape::Box {
            center: [x, y],
            half_extents: [hx, hy],
        } => vec![
            [x - hx, y - hy],
            [x + hx, y - hy],
            [x + hx, y + hy],
            [x - hx, y + hy],
        ],
        ObstacleShape::Polygon { points } => convex_hull(points),
    }
}

/// Foxglove's `time`: a timestamp as seconds and nanoseconds.
#[derive(Clone, Copy, Default, Serialize)]
struct Time {
    sec: u64,
    nsec: u32,
}

impl Time {
    fn from_nanos(nanos: u64) -> Time {
        Time {
            sec: nanos / 1_000_000_000,
            nsec: (nanos % 1_000_000_000) as u32,
        }
    }
}

/// `foxglove.Vector3` and `foxglove.Point3`.
#[derive(Serialize)]
struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

impl Vec3 {
    fn new(x: f64, y: f64, z: f64) -> Vec3 {
        Vec3 { x, y, z }
    }

    fn planar(p: [f64; 2]) -> Vec3 {
        Vec3::new(p[0], p[1], 0.0)
    }
}

/// `foxglove.Quaternion`.
#[derive(Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

/// `foxglove.Pose`.
#[derive(Serialize)]
struct Pose {
    position: Vec3,
    orientation: Quaternion,
}

impl Pose {
    /// Unrotated, at `p` in the plane.
    fn at(p: [f64; 2]) -> Pose {
        Pose {
            position: Vec3::planar(p),
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        }
    }
}

/// `foxglove.Color`.
#[derive(Clone, Copy, Serialize)]
struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

impl Color {
    const fn rgb(r: f64, g: f64, b: f64) -> Color {
        Color { r, g, b, a: 1.0 }
    }
}

/// `foxglove.KeyValuePair`.
#[derive(Serialize)]
struct KeyValue {
    key: &'static str,
    value: String,
}

impl KeyValue {
    fn new(key: &'static str, value: String) -> KeyValue {
        KeyValue { key, value }
    }
}

/// `foxglove.SpherePrimitive`.
#[derive(Serialize)]
struct Sphere {
    pose: Pose,
    size: Vec3,
    color: Color,
}

/// `foxglove.LinePrimitive`.
#[derive(Serialize)]
struct Line {
    #[serde(rename = "type")]
    kind: u8,
    pose: Pose,
    thickness: f64,
    scale_invariant: bool,
    points: Vec<Vec3>,
    color: Color,
    colors: [Color; 0],
    indices: [u32; 0],
}

impl Line {
    /// A closed polygon through `points` in the plane.
    fn closed(points: &[[f64; 2]], color: Color) -> Line {
        Line {
            kind: LINE_LOOP,
            pose: Pose::at([0.0, 0.0]),
            thickness: LINE_THICKNESS,
            scale_invariant: false,
            points: points.iter().map(|p| Vec3::planar(*p)).collect(),
            color,
            colors: [],
            indices: [],
        }
    }
}

/// `foxglove.TextPrimitive`.
#[derive(Serialize)]
struct Text {
    pose: Pose,
    billboard: bool,
    font_size: f64,
    scale_invariant: bool,
    color: Color,
    text: String,
}

impl Text {
    /// A label facing the camera, 14 px high whatever the zoom.
    fn label(p: [f64; 2], text: String) -> Text {
        Text {
            pose: Pose::at(p),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: Color::rgb(1.0, 1.0, 1.0),
            text,
        }
    }
}

/// A primitive list this recording never fills.
type Unused = [(); 0];

/// `foxglove.SceneEntity`: kept until replaced by the entity of the same id (zero lifetime).
#[derive(Serialize)]
struct Entity {
    timestamp: Time,
    frame_id: &'static str,
    id: String,
    lifetime: Time,
    frame_locked: bool,
    metadata: Vec<KeyValue>,
    arrows: Unused,
    cubes: Unused,
    spheres: Vec<Sphere>,
    cylinders: Unused,
    lines: Vec<Line>,
    triangles: Unused,
    texts: Vec<Text>,
    models: Unused,
}

impl Entity {
    fn new(timestamp: Time, id: String) -> Entity {
        Entity {
            timestamp,
            frame_id: FRAME,
            id,
            lifetime: Time::default(),
            frame_locked: false,
            metadata: Vec::new(),
            arrows: [],
            cubes: [],
            spheres: Vec::new(),
            cylinders: [],
            lines: Vec::new(),
            triangles: [],
            texts: Vec::new(),
            models: [],
        }
    }
}

/// `foxglove.SceneUpdate`.
#[derive(Serialize)]
struct SceneUpdate {
    deletions: Unused,
    entities: Vec<Entity>,
}

/// The JSON Schemas of the channels, written inline (no `$ref`) as Foxglove's own are.
mod schema {
    use serde_json::{Value, json};

    fn typed(kind: &str) -> Value {
        json!({ "type": kind })
    }

    fn array(items: Value) -> Value {
        json!({ "type": "array", "items": items })
    }

    fn object(title: &str, properties: Value) -> Value {
        json!({ "title": title, "type": "object", "properties": properties })
    }

    fn time(title: &str) -> Value {
        object(
            title,
            json!({ "sec": typed("integer"), "nsec": typed("integer") }),
        )
    }

    fn fields(title: &str, names: &[&str], kind: &str) -> Value {
        let properties: serde_json::Map<String, Value> =
            names.iter().map(|n| (n.to_string(), typed(kind))).collect();
        object(title, Value::Object(properties))
    }

    fn pose() -> Value {
        object(
            "foxglove.Pose",
            json!({
                "position": fields("foxglove.Vector3", &["x", "y", "z"], "number"),
                "orientation": fields("foxglove.Quaternion", &["x", "y", "z", "w"], "number"),
            }),
        )
    }

    fn color() -> Value {
        fields("foxglove.Color", &["r", "g", "b", "a"], "number")
    }

    fn per_robot(title: &str, row: Value) -> Value {
        object(
            title,
            json!({ "tick": typed("integer"), "t": typed("number"), "robots": array(row) }),
        )
    }

    pub(super) fn localization() -> Value {
        object(
            "corral.Localization",
            json!({
                "tick": typed("integer"),
                "t": typed("number"),
                "positions": array(array(typed("number"))),
                "stopped": array(typed("boolean")),
            }),
        )
    }

    pub(super) fn controls() -> Value {
        let pair = || array(typed("number"));
        let row = object(
            "corral.Control",
            json!({
                "id": typed("integer"),
                "u": pair(),
                "error": pair(),
                "coupling": typed("number"),
                "cluster": typed("integer"),
                "evolution": typed("integer"),
                "stamp": typed("number"),
                "h": pair(),
                "flags": typed("integer"),
            }),
        );
        per_robot("corral.Controls", row)
    }

    pub(super) fn link() -> Value {
        let names = [
            "id",
            "offered",
            "delivered",
            "dropped",
            "malformed",
            "from_the_future",
            "no_link",
        ];
        per_robot(
            "corral.Link",
            fields("corral.LinkCounts", &names, "integer"),
        )
    }

    pub(super) fn event() -> Value {
        object(
            "corral.Event",
            json!({
                "t": typed("number"),
                "kind": typed("string"),
                "robot": typed("integer"),
                "detail": typed("string"),
            }),
        )
    }

    pub(super) fn scene_update() -> Value {
        let unused = || array(object("unused", json!({})));
        let point = fields("foxglove.Point3", &["x", "y", "z"], "number");
        let sphere = object(
            "foxglove.SpherePrimitive",
            json!({
                "pose": pose(),
                "size": fields("foxglove.Vector3", &["x", "y", "z"], "number"),
                "color": color(),
            }),
        );
        let line = object(
            "foxglove.LinePrimitive",
            json!({
                "type": typed("integer"),
                "pose": pose(),
                "thickness": typed("number"),
                "scale_invariant": typed("boolean"),
                "points": array(point),
                "color": color(),
                "colors": array(color()),
                "indices": array(typed("integer")),
            }),
        );
        let text = object(
            "foxglove.TextPrimitive",
            json!({
                "pose": pose(),
                "billboard": typed("boolean"),
                "font_size": typed("number"),
                "scale_invariant": typed("boolean"),
                "color": color(),
                "text": typed("string"),
            }),
        );
        let entity = object(
            "foxglove.SceneEntity",
            json!({
                "timestamp": time("time"),
                "frame_id": typed("string"),
                "id": typed("string"),
                "lifetime": time("duration"),
                "frame_locked": typed("boolean"),
                "metadata": array(fields("foxglove.KeyValuePair", &["key", "value"], "string")),
                "arrows": unused(),
                "cubes": unused(),
                "spheres": array(sphere),
                "cylinders": unused(),
                "lines": array(line),
                "triangles": unused(),
                "texts": array(text),
                "models": unused(),
            }),
        );
        let deletion = object(
            "foxglove.SceneEntityDeletion",
            json!({ "timestamp": time("time"), "type": typed("integer"), "id": typed("string") }),
        );
        object(
            "foxglove.SceneUpdate",
            json!({ "deletions": array(deletion), "entities": array(entity) }),
        )
    }
}
