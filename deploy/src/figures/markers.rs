//! How the figures draw a robot: a marker per role, a colour per cluster.

use std::f64::consts::PI;

use plotters::prelude::*;

use super::input::Role;
use super::role_colour;

/// Colours of the clusters, by target index (cycling): none of the roles' colours, so a
/// cluster's hull and its leaders stand apart from targets and followers.
const CLUSTER_COLOURS: [RGBColor; 7] = [
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(127, 127, 127),
];

/// The colour of cluster `k`.
pub fn cluster_colour(k: u32) -> RGBColor {
    CLUSTER_COLOURS[k as usize % CLUSTER_COLOURS.len()]
}

/// How a robot is drawn.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    /// A target: a red star.
    Star,
    /// A leader: a diamond in its cluster's colour (blue outside every cluster).
    Diamond,
    /// A follower: a green disc.
    Disc,
    /// A killed robot: a black cross.
    Cross,
}

/// The markers and their legend labels.
pub const MARKERS: [(Marker, &str); 4] = [
    (Marker::Star, "target"),
    (Marker::Diamond, "leader"),
    (Marker::Disc, "follower"),
    (Marker::Cross, "killed"),
];

impl Marker {
    /// A robot's marker: by its role, or a cross once it is killed.
    pub fn of(role: Role, killed: bool) -> Marker {
        match (killed, role) {
            (true, _) => Marker::Cross,
            (false, Role::Target) => Marker::Star,
            (false, Role::Leader) => Marker::Diamond,
            (false, Role::Follower) => Marker::Disc,
        }
    }

    /// The marker of radius `size` px centred on the pixel `(x, y)`, filled with `fill` (a
    /// cross is always black).
    pub fn shape<DB: DrawingBackend>(
        self,
        (x, y): (i32, i32),
        size: i32,
        fill: RGBColor,
    ) -> DynElement<'static, DB, (i32, i32)> {
        let around = |offsets: Vec<(i32, i32)>| -> Vec<(i32, i32)> {
            offsets
                .into_iter()
                .map(|(dx, dy)| (x + dx, y + dy))
                .collect()
        };
        match self {
            Marker::Star => Polygon::new(around(star(size)), fill.filled()).into_dyn(),
            Marker::Diamond => Polygon::new(around(diamond(size)), fill.filled()).into_dyn(),
            Marker::Disc => Circle::new((x, y), size, fill.filled()).into_dyn(),
            Marker::Cross => Cross::new((x, y), size, BLACK.stroke_width(2)).into_dyn(),
        }
    }

    /// The marker's colour for a robot of `role` in `cluster`: a leader takes its cluster's.
    pub fn colour(role: Role, cluster: Option<u32>) -> RGBColor {
        match (role, cluster) {
            (Role::Leader, Some(k)) => cluster_colour(k),
            _ => role_colour(role),
        }
    }
}

/// A five-pointed star of outer radius `r` px, pointing up, as pixel offsets.
fn star(r: i32) -> Vec<(i32, i32)> {
    let r = f64::from(r) * 1.4;
    (0..10)
        .map(|k| {
            let a = -PI / 2.0 + f64::from(k) * PI / 5.0;
            let radius = if k % 2 == 0 { r } else { r * 0.45 };
            (
                (radius * a.cos()).round() as i32,
                (radius * a.sin()).round() as i32,
            )
        })
        .collect()
}

/// A diamond of half-diagonal `r` px, as pixel offsets.
fn diamond(r: i32) -> Vec<(i32, i32)> {
    let r = r + r / 3;
    vec![(0, -r), (r, 0), (0, r), (-r, 0)]
}
