//! Foxglove message types the scene is made of (`foxglove.SceneUpdate` and its parts),
//! serialized as Foxglove's JSON schemas expect.

use serde::Serialize;

/// The frame every scene entity is drawn in.
const FRAME: &str = "arena";
/// Width of outlines and hulls (m).
const LINE_THICKNESS: f64 = 0.02;
/// Foxglove's `LineType.LINE_LOOP`.
const LINE_LOOP: u8 = 1;

/// Foxglove's `time`: a timestamp as seconds and nanoseconds.
#[derive(Clone, Copy, Default, Serialize)]
pub(super) struct Time {
    sec: u64,
    nsec: u32,
}

impl Time {
    pub(super) fn from_nanos(nanos: u64) -> Time {
        Time {
            sec: nanos / 1_000_000_000,
            nsec: (nanos % 1_000_000_000) as u32,
        }
    }
}

/// `foxglove.Vector3` and `foxglove.Point3`.
#[derive(Serialize)]
pub(super) struct Vec3 {
    x: f64,
    y: f64,
    z: f64,
}

impl Vec3 {
    pub(super) fn new(x: f64, y: f64, z: f64) -> Vec3 {
        Vec3 { x, y, z }
    }

    pub(super) fn planar(p: [f64; 2]) -> Vec3 {
        Vec3::new(p[0], p[1], 0.0)
    }
}

/// `foxglove.Quaternion`.
#[derive(Serialize)]
pub(super) struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

/// `foxglove.Pose`.
#[derive(Serialize)]
pub(super) struct Pose {
    position: Vec3,
    orientation: Quaternion,
}

impl Pose {
    /// Unrotated, at `p` in the plane.
    pub(super) fn at(p: [f64; 2]) -> Pose {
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
pub(super) struct Color {
    r: f64,
    g: f64,
    b: f64,
    a: f64,
}

impl Color {
    pub(super) const fn rgb(r: f64, g: f64, b: f64) -> Color {
        Color { r, g, b, a: 1.0 }
    }
}

/// `foxglove.KeyValuePair`.
#[derive(Serialize)]
pub(super) struct KeyValue {
    key: &'static str,
    value: String,
}

impl KeyValue {
    pub(super) fn new(key: &'static str, value: String) -> KeyValue {
        KeyValue { key, value }
    }
}

/// `foxglove.SpherePrimitive`.
#[derive(Serialize)]
pub(super) struct Sphere {
    pub(super) pose: Pose,
    pub(super) size: Vec3,
    pub(super) color: Color,
}

/// `foxglove.LinePrimitive`.
#[derive(Serialize)]
pub(super) struct Line {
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
    pub(super) fn closed(points: &[[f64; 2]], color: Color) -> Line {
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
pub(super) struct Text {
    pose: Pose,
    billboard: bool,
    font_size: f64,
    scale_invariant: bool,
    color: Color,
    text: String,
}

impl Text {
    /// A label facing the camera, 14 px high whatever the zoom.
    pub(super) fn label(p: [f64; 2], text: String) -> Text {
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
pub(super) type Unused = [(); 0];

/// `foxglove.SceneEntity`: kept until replaced by the entity of the same id (zero lifetime).
#[derive(Serialize)]
pub(super) struct Entity {
    timestamp: Time,
    frame_id: &'static str,
    id: String,
    lifetime: Time,
    frame_locked: bool,
    pub(super) metadata: Vec<KeyValue>,
    arrows: Unused,
    cubes: Unused,
    pub(super) spheres: Vec<Sphere>,
    cylinders: Unused,
    pub(super) lines: Vec<Line>,
    triangles: Unused,
    pub(super) texts: Vec<Text>,
    models: Unused,
}

impl Entity {
    pub(super) fn new(timestamp: Time, id: String) -> Entity {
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
pub(super) struct SceneUpdate {
    pub(super) deletions: Unused,
    pub(super) entities: Vec<Entity>,
}
